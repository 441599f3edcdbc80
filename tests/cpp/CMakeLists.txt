# C++ loader of an exported sIGP planner (``sigp export``): plans one step of a
# scene read from a text file and prints the result.
#
#   cmake -S tests/cpp -B /tmp/sigp-cpp -DCMAKE_PREFIX_PATH="$(python -c 'import torch; print(torch.utils.cmake_prefix_path)')"
#   cmake --build /tmp/sigp-cpp
#   /tmp/sigp-cpp/plan_scene planner.pt tests/cpp/scene.txt
#
# Without CMAKE_PREFIX_PATH/Torch_DIR the Python interpreter found first (or
# -DPython3_EXECUTABLE=...) is asked for torch.utils.cmake_prefix_path.
cmake_minimum_required(VERSION 3.18)
project(sigp_plan_scene LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

if(NOT Torch_DIR AND NOT CMAKE_PREFIX_PATH)
  find_package(Python3 COMPONENTS Interpreter REQUIRED)
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c "import torch.utils; print(torch.utils.cmake_prefix_path)"
    OUTPUT_VARIABLE SIGP_TORCH_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE
    RESULT_VARIABLE SIGP_TORCH_RC)
  if(NOT SIGP_TORCH_RC EQUAL 0)
    message(FATAL_ERROR "could not import torch with ${Python3_EXECUTABLE}; pass -DCMAKE_PREFIX_PATH=<torch.utils.cmake_prefix_path>")
  endif()
  list(APPEND CMAKE_PREFIX_PATH "${SIGP_TORCH_PREFIX}")
endif()

find_package(Torch REQUIRED)

add_executable(plan_scene plan_scene.cpp)
target_link_libraries(plan_scene PRIVATE ${TORCH_LIBRARIES})
target_compile_options(plan_scene PRIVATE ${TORCH_CXX_FLAGS_LIST})
