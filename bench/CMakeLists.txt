find_package(benchmark REQUIRED)

add_executable(sim_bench sim_bench.cc)
target_link_libraries(sim_bench PRIVATE skystitch_sim skystitch_compile_options benchmark::benchmark)
target_compile_definitions(sim_bench PRIVATE SKYSTITCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
