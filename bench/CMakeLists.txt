find_package(benchmark REQUIRED)

add_executable(sim_bench sim_bench.cc)
target_link_libraries(sim_bench PRIVATE skystitch_sim skystitch_compile_options benchmark::benchmark)
target_compile_definitions(sim_bench PRIVATE SKYSTITCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(stitch_bench stitch_bench.cc)
target_link_libraries(stitch_bench PRIVATE skystitch_station skystitch_compose skystitch_estimate skystitch_match skystitch_feature
                      skystitch_compile_options benchmark::benchmark opencv_imgcodecs opencv_imgproc)
target_compile_definitions(stitch_bench PRIVATE SKYSTITCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
