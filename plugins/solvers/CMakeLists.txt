# libposevote_solvers.so: solver/kabsch, refiner/ceres, refiner/icp (torch-free).
#
# PCL's config would look for VTK (and through it MPI and Qt) for its io and visualisation
# parts, which this family does not use (docs/references.md §9).
set(CMAKE_DISABLE_FIND_PACKAGE_VTK ON)
set(CMAKE_DISABLE_FIND_PACKAGE_OpenNI ON)
set(CMAKE_DISABLE_FIND_PACKAGE_OpenNI2 ON)
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search registration features)

posevote_add_plugin_library(NAME solvers ENTRY entry.cc
  SOURCES
    ceres_refiner.cc
    common.cc
    icp_refiner.cc
    kabsch.cc
    normals.cc
    register.cc
  LIBS Ceres::ceres ${PCL_LIBRARIES})
# The PCL targets carry their include folders (as -isystem) and -DDISABLE_VTK themselves.
# GCC 12 at -O3 reports -Warray-bounds inside Eigen's SSE packet loads of 3-float vectors when
# they are inlined from PCL's ICP templates (TransformationEstimationSymmetricPointToPlaneLLS,
# Eigen::umeyama); the loads are Eigen's own partial-packet handling, not out-of-bounds reads.
set_source_files_properties(icp_refiner.cc PROPERTIES COMPILE_OPTIONS -Wno-array-bounds)
