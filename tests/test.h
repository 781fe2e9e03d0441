/* test.h -- the house test harness.
 *
 * A test file defines tests with LM_TEST(name) { ... }; they register
 * themselves at start-up and tests/runner.c runs each in a forked child
 * (so a crash fails one test, not the run), prints "ok NAME" or
 * "FAIL NAME: why", and ends with "N passed, N failed".  Arguments to the
 * runner are substrings; only tests whose name contains one of them run.
 * "run --list [SUBSTRING...]" prints the selected tests' names and files
 * and runs nothing.
 *
 * LM_CHECK(cond, fmt, ...) fails the test with a message and returns.
 * LM_NOTE(fmt, ...) prints a figure the test measured (the closing notes
 * quote them).  Tests must assert real properties: no check that cannot
 * fail.
 */
#ifndef LM_TEST_H
#define LM_TEST_H

#include <stdio.h>
#include <stdlib.h>

typedef void (*lm_test_fn)(void);
void lm_test_register(const char *name, lm_test_fn fn, const char *file);
void lm_test_fail(const char *file, int line, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
extern int lm_test_failed;
/* Paths the build passes in: the source tree and the build folder. */
const char *lm_test_srcdir(void);
const char *lm_test_builddir(void);
/* A fresh scratch folder for this test (under the build folder). */
const char *lm_test_tmpdir(void);
/* A second one outside the checkout, made on the first call: a mkdtemp
 * folder under /tmp of mode 0755, for a process running as another user
 * (nginx as nobody) that could not reach the build folder, wherever the
 * checkout lives.  Removed when the test passes, kept (and named on
 * stderr) when it fails.  NULL if it cannot be made. */
const char *lm_test_outside_tmpdir(void);
/* Runs the build's lumatrix with args (a shell word list); its stdout and
 * stderr, cut to outlen - 1 bytes, in out.  Returns the exit status, or -1
 * when it could not be started or did not exit. */
int lm_test_run_cli(const char *args, char *out, size_t outlen);
/* A loopback TCP port that was free a moment ago (bound, read, closed). */
int lm_test_free_port(void);

#define LM_TEST(name)                                                        \
	static void name(void);                                              \
	__attribute__((constructor)) static void name##_register(void)       \
	{                                                                    \
		lm_test_register(#name, name, __FILE__);                     \
	}                                                                    \
	static void name(void)

#define LM_CHECK(cond, ...)                                                  \
	do {                                                                 \
		if (!(cond)) {                                               \
			lm_test_fail(__FILE__, __LINE__, __VA_ARGS__);       \
			return;                                              \
		}                                                            \
	} while (0)

#define LM_NOTE(...)                                                         \
	do {                                                                 \
		fprintf(stderr, "  note: " __VA_ARGS__);                     \
		fputc('\n', stderr);                                         \
	} while (0)

#endif
