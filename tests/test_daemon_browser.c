/* test_daemon_browser.c -- lumatrixd end to end: the web console in headless
 * Chromium (tests/browser/): the page's views and its pixel inspector
 * against the EXR, and the console behind --token-file. The daemon and the
 * HTTP client: daemon_client.h. */
#include "daemon_client.h"

/* The console's pixel and error against the EXRs they came from: the
 * browser test's results.json names them. */
static void check_browser_results(const char *dir)
{
	char path[1024], err[256], cmd[4096], line[64];
	snprintf(path, sizeof(path), "%s/results.json", dir);
	json_t *r = json_load_file(path, 0, NULL);
	LM_CHECK(r, "no %s", path);
	json_t *px = json_object_get(r, "pixel"), *cmp = json_object_get(r, "compare");
	json_t *fi = json_object_get(r, "first_image");
	LM_CHECK(px && cmp && fi, "results lack pixel, compare or first_image");
	LM_NOTE("first image on screen %.3f s after the click, the daemon's first_image %.3f s "
		"(lag %.3f s, bound 1 s)",
		json_real_value(json_object_get(fi, "on_screen_after_click")),
		json_real_value(json_object_get(fi, "first_image")),
		json_real_value(json_object_get(fi, "lag")));
	struct lm_image *img = lm_image_read_exr(json_string_value(json_object_get(px, "exr")), err,
						 sizeof(err));
	LM_CHECK(img, "%s", err);
	int x = (int)json_integer_value(json_object_get(px, "x"));
	int y = (int)json_integer_value(json_object_get(px, "y"));
	LM_CHECK(x >= 0 && y >= 0 && x < img->width && y < img->height, "pixel (%d, %d)", x, y);
	for (int c = 0; c < 3; c++) {
		double shown = json_number_value(json_array_get(json_object_get(px, "rgb"), (size_t)c));
		double exr = img->rgb[3 * ((size_t)y * img->width + x) + c];
		LM_CHECK(fabs(shown - exr) <= 1e-6 * fabs(exr) + 1e-12,
			 "inspector at (%d, %d) channel %d: %.9g, the EXR %.9g", x, y, c, shown, exr);
	}
	LM_NOTE("inspector at (%d, %d) equals the EXR: %.6g %.6g %.6g", x, y,
		img->rgb[3 * ((size_t)y * img->width + x)], img->rgb[3 * ((size_t)y * img->width + x) + 1],
		img->rgb[3 * ((size_t)y * img->width + x) + 2]);
	lm_image_free(img);
	snprintf(cmd, sizeof(cmd), "%s/lumatrix compare %s %s", lm_test_builddir(),
		 json_string_value(json_object_get(cmp, "image_exr")),
		 json_string_value(json_object_get(cmp, "reference_exr")));
	FILE *p = popen(cmd, "r");
	LM_CHECK(p && fgets(line, sizeof(line), p), "no output from %s", cmd);
	LM_CHECK(pclose(p) == 0, "%s failed", cmd);
	double cli = atof(line), shown = json_number_value(json_object_get(cmp, "shown"));
	LM_CHECK(cli > 0 && fabs(shown - cli) <= 1.5e-6, "compare view %.9f, lumatrix compare %.6f",
		 shown, cli);
	LM_NOTE("compare view %.6f, lumatrix compare %.6f", shown, cli);
	json_decref(r);
}

LM_TEST(daemon_browser_page)
{
	struct daemon d;
	char cmd[4096];
	struct stat st;
	LM_CHECK(access("/usr/bin/chromium", X_OK) == 0, "no /usr/bin/chromium (deploy/install-deps.sh)");
	snprintf(cmd, sizeof(cmd), "%s/tests/browser/node_modules/playwright-core", lm_test_srcdir());
	LM_CHECK(access(cmd, R_OK) == 0, "no %s (npm ci --prefix tests/browser)", cmd);
	LM_CHECK(daemon_start(&d, NULL) == 0, "daemon did not start (see %s)", d.log);
	snprintf(cmd, sizeof(cmd), "node %s/tests/browser/run.js http://127.0.0.1:%d/ %s %s %s/scenes/cornell.glb >&2",
		 lm_test_srcdir(), d.port, lm_test_tmpdir(), lm_test_tmpdir(), lm_test_builddir());
	int rc = system(cmd);
	daemon_stop(&d, 10);
	if (rc != 0) {
		/* The daemon's side of a failure, on the test's stderr. */
		snprintf(cmd, sizeof(cmd), "tail -n 40 %s >&2", d.log);
		if (system(cmd) != 0)
			fprintf(stderr, "  (no daemon log at %s)\n", d.log);
	}
	LM_CHECK(rc == 0, "browser test failed (exit %d; screenshots in %s)", rc, lm_test_tmpdir());
	check_browser_results(lm_test_tmpdir());
	snprintf(cmd, sizeof(cmd), "%s/job.png", lm_test_tmpdir());
	LM_CHECK(stat(cmd, &st) == 0 && st.st_size > 1000, "no screenshot at %s", cmd);
	LM_NOTE("screenshots of the views: %s/{jobs-empty,new-job,job-running,job,jobs,compare,scenes,frames}.png",
		lm_test_tmpdir());
}

/* The web console behind --token-file (tests/browser/token.js): one prompt
 * on the first 401, the token kept in sessionStorage, the live image
 * loaded with ?access_token=, and a frames job's frame image and EXR link
 * (frames/N/image.*?access_token=) too, with no 401 after the prompt. */
LM_TEST(daemon_browser_token)
{
	struct daemon d;
	char cmd[4096], tokens[1024];
	LM_CHECK(access("/usr/bin/chromium", X_OK) == 0, "no /usr/bin/chromium (deploy/install-deps.sh)");
	snprintf(cmd, sizeof(cmd), "%s/tests/browser/node_modules/playwright-core", lm_test_srcdir());
	LM_CHECK(access(cmd, R_OK) == 0, "no %s (npm ci --prefix tests/browser)", cmd);
	snprintf(tokens, sizeof(tokens), "%s/tokens", lm_test_tmpdir());
	LM_CHECK(write_text(tokens, "alice submit " TOK_ALICE "\n") == 0, "write %s", tokens);
	LM_CHECK(daemon_start(&d, "--token-file", tokens, NULL) == 0,
		 "daemon did not start (see %s)", d.log);
	snprintf(cmd, sizeof(cmd), "node %s/tests/browser/token.js http://127.0.0.1:%d/ %s %s >&2",
		 lm_test_srcdir(), d.port, TOK_ALICE, lm_test_tmpdir());
	int rc = system(cmd);
	daemon_stop(&d, 10);
	LM_CHECK(rc == 0, "browser token test failed (exit %d; daemon log %s)", rc, d.log);
}
