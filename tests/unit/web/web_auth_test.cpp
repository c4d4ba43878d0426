// The web page's sign-in bookkeeping (daemon/web/web_auth.h): cookies, sessions, the brake on
// wrong tokens. The page itself, over HTTP and in a browser: tests/web/test_web_page.py.
#include "daemon/web/web_auth.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <set>

namespace handscan::web {
namespace {

using Clock = std::chrono::steady_clock;
using service::Caller;
using service::Role;

TEST(Cookie, FindsTheNamedValueOnlyWhole) {
  EXPECT_EQ(cookieValue("hs_session=abc", "hs_session"), "abc");
  EXPECT_EQ(cookieValue("a=1; hs_session=abc; b=2", "hs_session"), "abc");
  EXPECT_EQ(cookieValue("xhs_session=no; hs_sessionx=no", "hs_session"), "");
  EXPECT_EQ(cookieValue("hs_session", "hs_session"), "");
  EXPECT_EQ(cookieValue("", "hs_session"), "");
  EXPECT_EQ(cookieValue(";;; hs_session=; a=1", "hs_session"), "");
  EXPECT_EQ(cookieValue(std::string(100000, ';') + "hs_session=z", "hs_session"), "z");
}

TEST(Random, SixtyFourHexCharactersNeverTheSame) {
  std::set<std::string> seen;
  for (int i = 0; i < 100; ++i) {
    const std::string s = randomHex32();
    ASSERT_EQ(s.size(), 64u);
    EXPECT_EQ(s.find_first_not_of("0123456789abcdef"), std::string::npos) << s;
    EXPECT_TRUE(seen.insert(s).second);
  }
}

TEST(Random, ConstantTimeEqualityIsEquality) {
  EXPECT_TRUE(equalConstantTime("abc", "abc"));
  EXPECT_FALSE(equalConstantTime("abc", "abd"));
  EXPECT_FALSE(equalConstantTime("abc", "ab"));
  EXPECT_FALSE(equalConstantTime("", "a"));
  EXPECT_TRUE(equalConstantTime("", ""));
}

TEST(WebSessions, OpenFindCloseAndEndWhenIdle) {
  WebSessions s;
  const auto t0 = Clock::now();
  const std::string id = s.open(Caller{"alice", Role::kViewer, ""}, "tok", t0);
  auto w = s.find(id, t0 + std::chrono::minutes(1));
  ASSERT_TRUE(w);
  EXPECT_EQ(w->caller.name, "alice");
  EXPECT_EQ(w->token, "tok");
  EXPECT_EQ(w->csrf.size(), 64u);
  EXPECT_NE(w->csrf, id);
  std::string other = id;
  other[0] = other[0] == '0' ? '1' : '0';
  EXPECT_FALSE(s.find(other, t0)) << "another id";
  EXPECT_FALSE(s.find("", t0));
  // Each use refreshes it; 12 h without one ends it.
  EXPECT_TRUE(s.find(id, t0 + std::chrono::hours(11)));
  EXPECT_TRUE(s.find(id, t0 + std::chrono::hours(22)));
  EXPECT_FALSE(s.find(id, t0 + std::chrono::hours(35)));
  EXPECT_EQ(s.size(), 0u);
  const std::string id2 = s.open(Caller{"bob", Role::kOperator, ""}, "t2", t0);
  s.close(id2);
  EXPECT_FALSE(s.find(id2, t0));
}

TEST(WebSessions, TheOldestEndsBeyondTheLimit) {
  WebSessions s;
  const auto t0 = Clock::now();
  const std::string first = s.open(Caller{"a", Role::kViewer, ""}, "t", t0);
  for (size_t i = 1; i < WebSessions::kMaxSessions; ++i)
    s.open(Caller{"a", Role::kViewer, ""}, "t", t0 + std::chrono::seconds(i));
  EXPECT_TRUE(s.find(first, t0 + std::chrono::hours(1)));  // now the newest in use
  s.open(Caller{"a", Role::kViewer, ""}, "t", t0 + std::chrono::hours(2));
  EXPECT_EQ(s.size(), WebSessions::kMaxSessions);
  EXPECT_TRUE(s.find(first, t0 + std::chrono::hours(2)));
}

TEST(SignInBrake, FiveFreeThenEachWaitsUntilForgotten) {
  SignInBrake b;
  const auto t0 = Clock::now();
  for (int i = 0; i < SignInBrake::kFree; ++i) {
    EXPECT_EQ(b.delay("10.0.0.1", t0), Clock::duration::zero()) << i;
    b.failed("10.0.0.1", t0);
  }
  EXPECT_EQ(b.delay("10.0.0.1", t0), SignInBrake::kDelay);
  EXPECT_EQ(b.delay("10.0.0.2", t0), Clock::duration::zero()) << "another address";
  EXPECT_EQ(b.delay("10.0.0.1", t0 + std::chrono::minutes(11)), Clock::duration::zero());
  // A failure after the quiet time counts from one again.
  b.failed("10.0.0.1", t0 + std::chrono::minutes(11));
  EXPECT_EQ(b.delay("10.0.0.1", t0 + std::chrono::minutes(11)), Clock::duration::zero());
  for (int i = 0; i < 4; ++i)
    b.failed("10.0.0.1", t0 + std::chrono::minutes(11));
  EXPECT_EQ(b.delay("10.0.0.1", t0 + std::chrono::minutes(11)), SignInBrake::kDelay);
  b.succeeded("10.0.0.1");
  EXPECT_EQ(b.delay("10.0.0.1", t0 + std::chrono::minutes(11)), Clock::duration::zero());
}

}  // namespace
}  // namespace handscan::web
