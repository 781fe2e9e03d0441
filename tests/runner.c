/* runner.c -- runs every registered test in its own child process.
 * See test.h.  Exit status: 0 if all passed, 1 otherwise. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include "test.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <stdarg.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define MAX_TESTS 512

struct test {
	const char *name, *file;
	lm_test_fn fn;
};

static struct test tests[MAX_TESTS];
static int ntests;
int lm_test_failed;
static char tmpdir[1024];
static char outside[64]; /* lm_test_outside_tmpdir's, "" until asked for */

void lm_test_register(const char *name, lm_test_fn fn, const char *file)
{
	if (ntests < MAX_TESTS)
		tests[ntests++] = (struct test){ name, file, fn };
}

void lm_test_fail(const char *file, int line, const char *fmt, ...)
{
	va_list ap;
	fprintf(stderr, "  %s:%d: ", file, line);
	va_start(ap, fmt);
	vfprintf(stderr, fmt, ap);
	va_end(ap);
	fputc('\n', stderr);
	lm_test_failed = 1;
}

const char *lm_test_srcdir(void)
{
#ifdef LM_SRCDIR
	return LM_SRCDIR;
#else
	return ".";
#endif
}

const char *lm_test_builddir(void)
{
#ifdef LM_BUILDDIR
	return LM_BUILDDIR;
#else
	return "build";
#endif
}

int lm_test_free_port(void)
{
	int fd = socket(AF_INET, SOCK_STREAM, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET };
	socklen_t sl = sizeof(sa);
	sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	bind(fd, (struct sockaddr *)&sa, sizeof(sa));
	getsockname(fd, (struct sockaddr *)&sa, &sl);
	close(fd);
	return ntohs(sa.sin_port);
}

int lm_test_run_cli(const char *args, char *out, size_t outlen)
{
	char cmd[2048];
	snprintf(cmd, sizeof(cmd), "%s/lumatrix %s 2>&1", lm_test_builddir(), args);
	FILE *f = popen(cmd, "r");
	if (!f)
		return -1;
	size_t n = fread(out, 1, outlen - 1, f);
	out[n] = 0;
	int st = pclose(f);
	return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

const char *lm_test_outside_tmpdir(void)
{
	if (!outside[0]) {
		snprintf(outside, sizeof(outside), "/tmp/lumatrix-test-XXXXXX");
		if (!mkdtemp(outside) || chmod(outside, 0755)) {
			outside[0] = 0;
			return NULL;
		}
	}
	return outside;
}

const char *lm_test_tmpdir(void)
{
	return tmpdir;
}

static int selected(const char *name, int argc, char **argv)
{
	if (argc <= 1)
		return 1;
	for (int i = 1; i < argc; i++)
		if (strstr(name, argv[i]))
			return 1;
	return 0;
}

static int cmp_test(const void *a, const void *b)
{
	const struct test *x = a, *y = b;
	int c = strcmp(x->file, y->file);
	return c ? c : strcmp(x->name, y->name);
}

int main(int argc, char **argv)
{
	int passed = 0, failed = 0;
	qsort(tests, ntests, sizeof(tests[0]), cmp_test);
	if (argc > 1 && !strcmp(argv[1], "--list")) { /* names and files, nothing run */
		argv[1] = argv[0];
		for (int i = 0; i < ntests; i++)
			if (selected(tests[i].name, argc - 1, argv + 1))
				printf("%s %s\n", tests[i].name, tests[i].file);
		return 0;
	}
	for (int i = 0; i < ntests; i++) {
		struct test *t = &tests[i];
		if (!selected(t->name, argc, argv))
			continue;
		snprintf(tmpdir, sizeof(tmpdir), "%s/tmp/%s", lm_test_builddir(), t->name);
		char cmd[2200];
		snprintf(cmd, sizeof(cmd), "rm -rf '%s' && mkdir -p '%s'", tmpdir, tmpdir);
		if (system(cmd) != 0)
			fprintf(stderr, "warning: cannot make %s\n", tmpdir);
		struct timespec t0, t1;
		clock_gettime(CLOCK_MONOTONIC, &t0);
		fflush(stdout);
		fflush(stderr);
		pid_t pid = fork();
		if (pid == 0) {
			lm_test_failed = 0;
			t->fn();
			if (outside[0] && lm_test_failed) {
				fprintf(stderr, "  (scratch folder kept: %s)\n", outside);
			} else if (outside[0]) {
				snprintf(cmd, sizeof(cmd), "rm -rf '%s'", outside);
				if (system(cmd) != 0)
					fprintf(stderr, "warning: cannot remove %s\n", outside);
			}
			fflush(stdout);
			fflush(stderr);
			_exit(lm_test_failed ? 1 : 0);
		}
		int status = 0;
		waitpid(pid, &status, 0);
		clock_gettime(CLOCK_MONOTONIC, &t1);
		double secs = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
		if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
			printf("ok %s (%.2fs)\n", t->name, secs);
			passed++;
		} else {
			if (WIFSIGNALED(status))
				printf("FAIL %s: killed by signal %d\n", t->name, WTERMSIG(status));
			else
				printf("FAIL %s\n", t->name);
			failed++;
		}
		fflush(stdout);
	}
	printf("%d passed, %d failed\n", passed, failed);
	return failed ? 1 : 0;
}
