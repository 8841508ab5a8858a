# libposevote_voting.so: the voter plugins voter/wvwv, voter/meanshift and voter/ransac, plus
# synthetic votes with known truth for tests, benchmarks and voter swap experiments.
# OpenMP is public: MeanShift's row loop runs on an explicit thread count, and the static
# posevote_voting_impl carries the libgomp dependency to the tests and benchmarks.
posevote_add_plugin_library(NAME voting ENTRY entry.cc
  SOURCES
    register.cc
    vote_input.cc
    line_solver.cc
    wvwv.cc
    meanshift.cc
    ransac.cc
    synthetic_votes.cc
  LIBS OpenMP::OpenMP_CXX)
# sqrt in the vectorised IRLS loop: without errno it is one instruction, not a libm call.
target_compile_options(posevote_voting_impl PRIVATE -fno-math-errno)
