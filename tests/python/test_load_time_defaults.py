"""The package's load-time thread variables (OMP_WAIT_POLICY, OPENBLAS_THREAD_TIMEOUT) are the C++
policy's: `import posevote` in a clean environment sets what `posevote doctor` reports after its own
restart from a clean environment (docs/blas.md), keeps values the environment already has, and
sets nothing under POSEVOTE_KEEP_LIBRARY_DEFAULTS."""
import json
import os
import subprocess
import sys

from conftest import posevote_bin

NAMES = ("OMP_WAIT_POLICY", "OPENBLAS_THREAD_TIMEOUT")
PRINT_THEM = ("import json, os, posevote; "
              "print(json.dumps({k: os.environ.get(k) for k in %r}))" % (NAMES,))


def clean_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if k not in NAMES + ("POSEVOTE_KEEP_LIBRARY_DEFAULTS", "POSEVOTE_LOAD_TIME_DEFAULTS")}
    env.update(extra)
    return env


def after_import(env):
    run = subprocess.run([sys.executable, "-c", PRINT_THEM], env=env, capture_output=True, text=True, check=True)
    return json.loads(run.stdout)


def test_import_sets_the_values_the_executables_default_to():
    doctor = subprocess.run([posevote_bin(), "doctor", "--json"], env=clean_env(), capture_output=True, text=True,
                            check=True)
    threads = json.loads(doctor.stdout)["threads"]
    assert threads["policy"]["omp_wait_policy"] == "default"
    assert threads["policy"]["openblas_thread_timeout"] == "default"
    assert after_import(clean_env()) == {"OMP_WAIT_POLICY": threads["omp_wait_policy"],
                                         "OPENBLAS_THREAD_TIMEOUT": threads["openblas_thread_timeout"]}


def test_values_in_the_environment_are_kept():
    assert after_import(clean_env(OMP_WAIT_POLICY="ACTIVE", OPENBLAS_THREAD_TIMEOUT="4")) == {
        "OMP_WAIT_POLICY": "ACTIVE", "OPENBLAS_THREAD_TIMEOUT": "4"}


def test_keep_library_defaults_sets_nothing():
    assert after_import(clean_env(POSEVOTE_KEEP_LIBRARY_DEFAULTS="1")) == {
        "OMP_WAIT_POLICY": None, "OPENBLAS_THREAD_TIMEOUT": None}
