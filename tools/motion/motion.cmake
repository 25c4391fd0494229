# Motion I/O (BVH reader/writer) and motion preparation for the tools and tests: header-only,
# namespace nemf::motion, include as "motion/bvh.hpp" / "motion/motion_prep.hpp". Kept out of
# nemf::nemf (the core has no file I/O) and never installed.
if(NOT TARGET nemf_motion)
  add_library(nemf_motion INTERFACE)
  target_include_directories(nemf_motion INTERFACE ${CMAKE_CURRENT_LIST_DIR}/..)
  target_link_libraries(nemf_motion INTERFACE nemf::nemf)
endif()
