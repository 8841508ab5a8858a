# io_test: PLY meshes, keypoint files, BOP datasets and result CSVs, all through real files
# that the tests write to temporary folders.
posevote_add_test(NAME io_test
  SOURCES ply_test.cc keypoints_test.cc results_test.cc bop_test.cc dataset_test.cc bop_writer_test.cc
    out_of_memory_test.cc
  LIBS nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc)
