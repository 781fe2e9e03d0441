/* test_deploy.c -- the files in deploy/ are exercised, not only written:
 * the systemd units pass systemd-analyze verify against a real install
 * (make install into a scratch DESTDIR), where systemd-analyze exists. */
#include "test.h"
#include "util.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

/* Runs cmd through the shell; its stdout and stderr (a malloc'd string the
 * caller frees) in *out.  Returns the exit status, or -1. */
static int run_cmd(const char *cmd, char **out)
{
	char full[4096];
	snprintf(full, sizeof(full), "(%s) 2>&1", cmd);
	FILE *p = popen(full, "r");
	size_t cap = 4096, len = 0;
	char *buf = malloc(cap);
	if (!p || !buf) {
		free(buf);
		return -1;
	}
	for (size_t n; (n = fread(buf + len, 1, cap - len - 1, p)) > 0;) {
		len += n;
		if (len + 1 >= cap)
			buf = realloc(buf, cap *= 2);
	}
	buf[len] = 0;
	int st = pclose(p);
	*out = buf;
	return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

LM_TEST(deploy_systemd_units_verify)
{
	char cmd[4096], *out = NULL;
	const char *tmp = lm_test_tmpdir(), *src = lm_test_srcdir(), *build = lm_test_builddir();
	if (run_cmd("command -v systemd-analyze", &out) != 0) {
		LM_NOTE("systemd-analyze not present: units not verified");
		free(out);
		return;
	}
	free(out);
	/* the install the units point at, under a scratch root */
	snprintf(cmd, sizeof(cmd), "make -s -C %s install BUILD=%s DESTDIR=%s/root", src, build,
		 tmp);
	int rc = run_cmd(cmd, &out);
	LM_CHECK(rc == 0, "make install: %d\n%s", rc, out);
	free(out);
	snprintf(cmd, sizeof(cmd), "%s/root/usr/local/share/lumatrix/scenes/cornell.glb", tmp);
	LM_CHECK(access(cmd, R_OK) == 0, "make install left no %s", cmd);
	snprintf(cmd, sizeof(cmd), "%s/root/usr/local/share/lumatrix/web/app.js", tmp);
	LM_CHECK(access(cmd, R_OK) == 0, "make install left no %s", cmd);
	/* the committed units, with /usr/local/ moved under the scratch root */
	snprintf(cmd, sizeof(cmd),
		 "mkdir -p %s/units && for f in %s/deploy/systemd/*.service; do "
		 "sed 's|/usr/local/|%s/root/usr/local/|g' \"$f\" > %s/units/$(basename \"$f\"); done && "
		 "cd %s/units && systemd-analyze verify --man=no ./lumatrixd-api.service "
		 "./lumatrixd-worker@0.service ./lumatrixd-worker@1.service",
		 tmp, src, tmp, tmp, tmp);
	rc = run_cmd(cmd, &out);
	/* verify exits 0 on unknown keys and settings it ignores: any line
	 * it prints is a fault */
	LM_CHECK(rc == 0 && !out[0], "systemd-analyze verify: %d\n%s", rc, out);
	free(out);
	/* and it does look: a unit with a missing binary fails */
	snprintf(cmd, sizeof(cmd),
		 "cd %s/units && sed 's|bin/lumatrixd |bin/lumatrixd-missing |' lumatrixd-api.service "
		 "> broken.service && systemd-analyze verify --man=no ./broken.service",
		 tmp);
	rc = run_cmd(cmd, &out);
	LM_CHECK(rc != 0 || out[0], "a unit whose binary is missing passed verify");
	free(out);
	LM_NOTE("systemd-analyze verify: lumatrixd-api.service, lumatrixd-worker@0/1.service clean");
}
