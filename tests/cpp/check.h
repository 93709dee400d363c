/* ----------------------------------------------------------------------
   USER-RUBBLE: a minimal check harness for the C++ unit tests (no framework needed).

   CHECK(cond) and CHECK_NEAR(a, b, tol) record a failure with file, line and values and let
   the test go on; CHECK_MSG(cond, fmt, ...) does the same with a printf message of the figures
   behind the condition. A test program returns check_summary(), non-zero if anything failed,
   which ctest reports as a failure; or, for a table of named cases, run_cases(cases, argc,
   argv), which runs all of them or those named on the command line (ctest runs each case by
   name).
------------------------------------------------------------------------- */

#ifndef RUBBLE_TEST_CHECK_H
#define RUBBLE_TEST_CHECK_H

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <functional>

namespace RubbleTest {

inline int &failures()
{
  static int n = 0;
  return n;
}
inline int &checks()
{
  static int n = 0;
  return n;
}

inline void check(bool ok, const char *what, const char *file, int line)
{
  ++checks();
  if (ok) return;
  if (++failures() <= 50) std::printf("FAIL %s:%d: %s\n", file, line, what);
}

// |a - b| <= tol (absolute), printing both values on failure
inline void check_near(double a, double b, double tol, const char *what, const char *file, int line)
{
  ++checks();
  if (std::fabs(a - b) <= tol) return;
  if (++failures() <= 50)
    std::printf("FAIL %s:%d: %s: %.17g vs %.17g (|diff| %.3g > %.3g)\n", file, line, what, a, b,
                std::fabs(a - b), tol);
}

// a failed check with a printf message (the values behind the condition)
template <typename... Args>
inline void check_msg(bool ok, const char *what, const char *file, int line, const char *fmt,
                      Args... args)
{
  ++checks();
  if (ok) return;
  if (++failures() > 50) return;
  std::printf("FAIL %s:%d: %s: ", file, line, what);
  std::printf(fmt, args...);
  std::printf("\n");
}

// a named case of a test program
struct Case {
  const char *name;
  std::function<void()> run;
};

// run every case, or those named in argv[1..]; 2 when a name matches no case
template <std::size_t N> inline int run_cases(const Case (&cases)[N], int argc, char **argv)
{
  int ran = 0;
  for (const Case &c : cases) {
    bool selected = argc < 2;
    for (int a = 1; a < argc; ++a) selected = selected || std::strcmp(argv[a], c.name) == 0;
    if (!selected) continue;
    const int before = failures();
    std::printf("%s\n", c.name);
    c.run();
    std::printf("%s: %s\n", c.name, failures() == before ? "ok" : "FAILED");
    ++ran;
  }
  if (ran == 0) {
    std::printf("no such case; cases:");
    for (const Case &c : cases) std::printf(" %s", c.name);
    std::printf("\n");
    return 2;
  }
  return failures() == 0 ? 0 : 1;
}

inline int check_summary(const char *name)
{
  std::printf("%s: %d checks, %d failed\n", name, checks(), failures());
  return failures() == 0 ? 0 : 1;
}

}    // namespace RubbleTest

#define CHECK(cond) RubbleTest::check((cond), #cond, __FILE__, __LINE__)
#define CHECK_MSG(cond, ...) RubbleTest::check_msg((cond), #cond, __FILE__, __LINE__, __VA_ARGS__)
#define CHECK_NEAR(a, b, tol)                                                                      \
  RubbleTest::check_near((a), (b), (tol), #a " ~ " #b, __FILE__, __LINE__)

#endif
