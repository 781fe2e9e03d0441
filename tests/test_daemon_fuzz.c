/* test_daemon_fuzz.c -- lumatrixd end to end: the libFuzzer targets (job
 * parser, HTTP layer, glTF loader), each for a fixed seed and run count over
 * its corpus in tests/fuzz/. The daemon and the HTTP client:
 * daemon_client.h. */
#include "daemon_client.h"

/* A fixed seed and run count: the same inputs on every run, so a red test
 * means a change broke something, not that the dice found something new
 * (longer, unseeded runs belong outside the test suite). */
static void run_fuzzer_flags(const char *name, const char *corpus, int runs, const char *flags);

static void run_fuzzer(const char *name, const char *corpus, int runs)
{
	run_fuzzer_flags(name, corpus, runs, "");
}

/* -timeout=30: one input's wall-clock limit.  A legitimately large input
 * (the node-graph corpus mutated to a million mesh instances, under the
 * limit of 10 million) takes 4 CPU s under ASan, and up to 20 s of wall
 * on a loaded 2-core machine; a real hang is still caught. */
static void run_fuzzer_flags(const char *name, const char *corpus, int runs, const char *flags)
{
	char cmd[4096], bin[1024];
	snprintf(bin, sizeof(bin), "%s/fuzz/%s", lm_test_builddir(), name);
	LM_CHECK(access(bin, X_OK) == 0, "%s not built (make builds it with clang)", bin);
	snprintf(cmd, sizeof(cmd),
		 "mkdir -p %s/new && %s -seed=1 -runs=%d -max_total_time=300 -timeout=30 -rss_limit_mb=2048 -artifact_prefix=%s/ "
		 "-print_final_stats=1 %s %s/new %s/tests/fuzz/%s > %s/fuzz.log 2>&1",
		 lm_test_tmpdir(), bin, runs, lm_test_tmpdir(), flags, lm_test_tmpdir(), lm_test_srcdir(),
		 corpus, lm_test_tmpdir());
	int rc = system(cmd);
	snprintf(cmd, sizeof(cmd), "grep -E 'stat::number_of_executed_units|ERROR' %s/fuzz.log >&2",
		 lm_test_tmpdir());
	if (system(cmd)) {
	}
	LM_CHECK(rc == 0, "%s found a crash (see %s/fuzz.log)", name, lm_test_tmpdir());
}

LM_TEST(daemon_fuzz_job_parser)
{
	run_fuzzer("fuzz_job", "corpus_job", 2000000);
}

/* The HTTP layer in-process (tests/fuzz/fuzz_http.c); its state lives
 * for the whole run, so no leak check. */
LM_TEST(daemon_fuzz_http)
{
	run_fuzzer_flags("fuzz_http", "corpus_http", 1500, "-detect_leaks=0");
}

LM_TEST(daemon_fuzz_gltf_loader)
{
	run_fuzzer("fuzz_gltf", "corpus_gltf", 150000);
}
