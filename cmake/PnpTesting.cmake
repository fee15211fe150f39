# The one helper every test is registered through:
#   pnp_add_test(NAME <name> SOURCES <files...> LIBS <targets...> LABELS <unit|gradcheck|reference|slow>...)
# Each GoogleTest case becomes one ctest test carrying the labels, so `ctest -L gradcheck`
# selects by label and `ctest -j2` spreads the cases over both cores.
include(GoogleTest)
function(pnp_add_test)
  cmake_parse_arguments(T "" "NAME" "SOURCES;LIBS;LABELS" ${ARGN})
  foreach(label IN LISTS T_LABELS)
    if(NOT label MATCHES "^(unit|gradcheck|reference|slow)$")
      message(FATAL_ERROR "pnp_add_test(${T_NAME}): unknown label '${label}' (use unit, gradcheck, reference, slow)")
    endif()
  endforeach()
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_include_directories(${T_NAME} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(${T_NAME} PRIVATE
    PNP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    PNP_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
    PNP_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  pnp_apply_options(${T_NAME})
  set_target_properties(${T_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin/tests)
  gtest_discover_tests(${T_NAME} DISCOVERY_MODE PRE_TEST PROPERTIES LABELS "${T_LABELS}")
endfunction()
