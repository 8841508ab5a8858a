# io_test: PLY meshes, keypoint files, BOP datasets and result CSVs, all through real files
# that the tests write to temporary folders.
posevote_add_test(NAME io_test
  SOURCES ply_test.cc keypoints_test.cc results_test.cc bop_test.cc dataset_test.cc bop_writer_test.cc model_check_test.cc
    out_of_memory_test.cc
  LIBS nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc)

# io_npy_test: the .npy / .npz readers (io/npy.h) on files numpy writes at test time
# (make_npy_files.py, the npy_files fixture), good ones with a manifest of every element and
# damaged / unsupported ones with the error each must give.
set(POSEVOTE_NPY_FILES_DIR ${CMAKE_BINARY_DIR}/npy_files)
add_test(NAME io_npy_files
  COMMAND ${CMAKE_COMMAND} -E env PYTHONDONTWRITEBYTECODE=1
    /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/make_npy_files.py ${POSEVOTE_NPY_FILES_DIR})
set_tests_properties(io_npy_files PROPERTIES FIXTURES_SETUP npy_files)
posevote_add_test(NAME io_npy_test SOURCES npy_test.cc)
target_compile_definitions(io_npy_test PRIVATE POSEVOTE_NPY_FILES_DIR="${POSEVOTE_NPY_FILES_DIR}")
set_tests_properties(io_npy_test PROPERTIES FIXTURES_REQUIRED npy_files)
