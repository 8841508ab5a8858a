posevote_add_test(NAME solvers_test
  SOURCES
    ceres_refiner_test.cc
    icp_refiner_test.cc
    kabsch_test.cc
    residuals_test.cc
    register_test.cc
  LIBS posevote_solvers_impl)
