# skystitch_add_module(NAME <module> SOURCES ... [PUBLIC_LIBS ...] [PRIVATE_LIBS ...])
# A static library target skystitch_<module> with the include root src/, installed and exported.
function(skystitch_add_module)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;PUBLIC_LIBS;PRIVATE_LIBS" ${ARGN})
  set(target skystitch_${ARG_NAME})
  add_library(${target} STATIC ${ARG_SOURCES})
  add_library(skystitch::${ARG_NAME} ALIAS ${target})
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME ${ARG_NAME})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${target} PUBLIC ${ARG_PUBLIC_LIBS} PRIVATE skystitch_compile_options ${ARG_PRIVATE_LIBS})
  install(TARGETS ${target} EXPORT skystitchTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
endfunction()

# skystitch_add_test(NAME <name> SOURCES ... LIBS ... [LABELS ...])
# A GoogleTest executable whose tests ctest discovers one by one.
function(skystitch_add_test)
  if(NOT SKYSTITCH_ENABLE_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT;COST;RESOURCE_LOCK" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} skystitch_compile_options GTest::gtest GTest::gtest_main)
  target_compile_definitions(${ARG_NAME} PRIVATE
    SKYSTITCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SKYSTITCH_BINARY_DIR="${PROJECT_BINARY_DIR}")
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  # COST: ctest -j starts costlier tests first, so that the long ones do not run alone at the end
  # (ctest replaces it with measured times once it has run the suite in that build directory).
  # RESOURCE_LOCK: tests holding the same lock never run at the same time (real-time multi-process
  # tests, which would otherwise starve each other of the machine's cores).
  set(properties TIMEOUT ${ARG_TIMEOUT})
  if(ARG_LABELS)
    list(APPEND properties LABELS "${ARG_LABELS}")
  endif()
  if(ARG_COST)
    list(APPEND properties COST ${ARG_COST})
  endif()
  if(ARG_RESOURCE_LOCK)
    list(APPEND properties RESOURCE_LOCK ${ARG_RESOURCE_LOCK})
  endif()
  gtest_discover_tests(${ARG_NAME} DISCOVERY_TIMEOUT 60 PROPERTIES ${properties})
endfunction()

# skystitch_embed_file(TARGET <target> FILE <path relative to the project> SYMBOL <name>)
# Compiles the file's bytes into <target> as skystitch::embedded::<name> (and <name>_size),
# regenerated when the file changes (cmake/EmbedFile.cmake).
function(skystitch_embed_file)
  cmake_parse_arguments(ARG "" "TARGET;FILE;SYMBOL" "" ${ARGN})
  set(input "${PROJECT_SOURCE_DIR}/${ARG_FILE}")
  set(output "${CMAKE_CURRENT_BINARY_DIR}/embedded_${ARG_SYMBOL}.cc")
  add_custom_command(OUTPUT "${output}"
    COMMAND ${CMAKE_COMMAND} -DINPUT=${input} -DOUTPUT=${output} -DSYMBOL=${ARG_SYMBOL}
            -P "${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake"
    DEPENDS "${input}" "${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake"
    COMMENT "Embedding ${ARG_FILE}" VERBATIM)
  target_sources(${ARG_TARGET} PRIVATE "${output}")
endfunction()
