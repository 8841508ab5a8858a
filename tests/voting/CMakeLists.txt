posevote_add_test(NAME voting_test
  SOURCES
    voting_test_util.cc
    voter_contract_test.cc
    wvwv_test.cc
    meanshift_test.cc
    ransac_test.cc
    mask_filter_test.cc
    instances_test.cc
    pipeline_warnings_test.cc
    registration_test.cc
  LIBS posevote_voting_impl)
