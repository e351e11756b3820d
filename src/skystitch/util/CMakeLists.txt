skystitch_add_module(NAME util
  SOURCES log.cc progress.cc thread_pool.cc
  PUBLIC_LIBS spdlog::spdlog Threads::Threads)

skystitch_add_test(NAME util_test SOURCES status_test.cc thread_pool_test.cc LIBS skystitch_util)
