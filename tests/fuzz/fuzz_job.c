/* fuzz_job.c -- libFuzzer target for the daemon's job parser
 * (server/job_parse.c): any bytes must parse or be rejected with a field
 * and a message, never crash, leak or read out of bounds.  Built by the
 * Makefile with clang -fsanitize=fuzzer,address into $(BUILD)/fuzz/ and run
 * for a bounded time by tests/test_daemon_fuzz.c over tests/fuzz/corpus_job. */
#include "job_parse.h"
#include "params.h"

#include <assert.h>
#include <stdint.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	struct lmd_jobspec spec;
	char field[64], err[512];
	int rc = lmd_jobspec_parse((const char *)data, size, &spec, field, sizeof(field), err,
				  sizeof(err));
	if (rc == 0) {
		assert(spec.scene[0] && strlen(spec.scene) < sizeof(spec.scene));
		assert(spec.params.width >= 0 && spec.params.width <= lm_param_find("width")->max);
		assert(spec.params.height >= 0 &&
		       spec.params.height <= lm_param_find("height")->max);
	} else {
		assert(err[0] && strlen(field) < sizeof(field));
	}
	return 0;
}
