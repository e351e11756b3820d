skystitch_add_module(NAME util
  SOURCES csv.cc log.cc progress.cc thread_pool.cc
  PUBLIC_LIBS spdlog::spdlog Threads::Threads)

skystitch_add_test(NAME util_test
  SOURCES csv_test.cc status_test.cc thread_pool_test.cc bounded_queue_test.cc options_test.cc
  LIBS skystitch_util)
