# The web page's sign-in bookkeeping; the page over HTTP and in a browser: tests/web.
handscan_test(web_auth_test unit SOURCES web_auth_test.cpp LIBS handscan_web GTest::gmock_main
  PREFIX web.)
