posevote_add_test(NAME geometry_test SOURCES mesh_test.cc keypoints_test.cc allocator_test.cc)
