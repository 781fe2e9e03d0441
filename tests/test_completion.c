/* test_completion.c -- matrix completion (method_completion.c,
 * completion.h): the recovery exact on a low-rank matrix from a sampled
 * fraction of its entries; the sparse visibility entry point against the
 * oracle's rows; at sample_fraction 1 the image of MRCS with the same
 * representatives; the recovery's error (against that MRCS image, and
 * against the reference) falling as the sampled fraction grows;
 * progressive images and cancel; no estimate; the refusals (shadow maps,
 * target_error) and the method in /v1/params; a daemon job (progressive
 * images, its stats, cancel, the 400). */
#include "test.h"

#include "bvh.h"
#include "completion.h"
#include "gbuffer.h"
#include "image.h"
#include "oracle.h"
#include "render.h"
#include "scene.h"
#include "shade.h"
#include "util.h"
#include "vpl.h"
#include "../server/job_parse.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A rank-6 matrix 300 x 200, 12 rows known whole, every other row known
 * at 15 % of its entries (30, drawn at random): every entry recovered to
 * rounding, and the basis's rank is 6. */
LM_TEST(completion_recovery_exact_on_low_rank)
{
	enum { N = 300, K = 200, R = 6, B = 12 };
	double *U = malloc(N * R * sizeof(double)), *V = malloc(R * K * sizeof(double));
	double *A = malloc((size_t)N * K * sizeof(double)), *vt = malloc(K * B * sizeof(double));
	double sv[B];
	LM_CHECK(U && V && A && vt, "out of memory");
	lm_rng rng;
	lm_rng_seed(&rng, 7, 1);
	for (int k = 0; k < N * R; k++)
		U[k] = lm_rng_double(&rng) * 2 - 1;
	for (int k = 0; k < R * K; k++)
		V[k] = lm_rng_double(&rng) < 0.5; /* boolean-looking factors */
	for (int i = 0; i < N; i++)
		for (int c = 0; c < K; c++) {
			double s = 0;
			for (int r = 0; r < R; r++)
				s += U[i * R + r] * V[r * K + c];
			A[(size_t)i * K + c] = s;
		}
	int k = -1;
	LM_CHECK(lm_completion_basis(A, B, K, 1e-8, vt, sv, &k) == 0, "basis failed");
	LM_NOTE("basis singular values %.3g %.3g ... %.3g %.3g (7th)", sv[0], sv[1], sv[R - 1],
		sv[R]);
	LM_CHECK(k == R, "rank %d, expected %d", k, R);
	uint32_t cols[K], perm[K];
	double vals[K], coef[B], scr[B * (B + 1)], worst = 0;
	const int m = (int)(0.15 * K);
	for (int i = B; i < N; i++) {
		for (int c = 0; c < K; c++)
			perm[c] = (uint32_t)c;
		for (int s = 0; s < m; s++) {
			uint32_t t = (uint32_t)s + lm_rng_below(&rng, (uint32_t)(K - s)), x = perm[t];
			perm[t] = perm[s];
			perm[s] = x;
			cols[s] = x;
			vals[s] = A[(size_t)i * K + x];
		}
		LM_CHECK(lm_completion_row(vt, k, cols, vals, (size_t)m, coef, scr) == 0, "row %d", i);
		for (int c = 0; c < K; c++)
			worst = fmax(worst, fabs(lm_completion_at(vt, k, (uint32_t)c, coef) -
						 A[(size_t)i * K + c]));
	}
	LM_NOTE("largest error over %d recovered rows from %d of %d entries: %.3g", N - B, m, K,
		worst);
	LM_CHECK(worst < 1e-6, "recovery error %.3g", worst);
	/* Fewer basis rows than the rank cannot span it: the same rows are
	 * then far off (the test can fail). */
	LM_CHECK(lm_completion_basis(A, 3, K, 1e-8, vt, sv, &k) == 0 && k == 3, "rank-3 basis");
	double off = 0;
	for (int s = 0; s < m; s++)
		cols[s] = (uint32_t)s, vals[s] = A[(size_t)(B + 1) * K + s];
	lm_completion_row(vt, k, cols, vals, (size_t)m, coef, scr);
	for (int c = 0; c < K; c++)
		off = fmax(off, fabs(lm_completion_at(vt, k, (uint32_t)c, coef) -
				     A[(size_t)(B + 1) * K + c]));
	LM_CHECK(off > 1e-3, "a rank-3 basis recovered a rank-6 row (%.3g)", off);
	free(U);
	free(V);
	free(A);
	free(vt);
}

struct world {
	struct lm_scene *s;
	struct lm_bvh *b;
	struct lm_vpl_set *v;
};

static void world_close(struct world *w)
{
	lm_vpl_set_free(w->v);
	lm_bvh_destroy(w->b);
	lm_scene_free(w->s);
}

/* The scene, its BVH and nvpl VPLs; -1 with err (what was opened closed
 * again) on failure. */
static int world_open(struct world *w, const char *scene, size_t nvpl, char *err, size_t errlen)
{
	memset(w, 0, sizeof(*w));
	struct lm_vpl_params vp = { .count = nvpl, .seed = 1 };
	if ((w->s = lm_scene_open(scene, NULL, err, errlen)) &&
	    (w->b = lm_bvh_create(w->s, err, errlen)) &&
	    (w->v = lm_vpl_trace(w->s, w->b, &vp, err, errlen)))
		return 0;
	world_close(w);
	return -1;
}

#define SIZE 48

static struct lm_image *render(struct world *w, struct lm_render_params p,
			       struct lm_render_stats *st, lm_progress_fn fn, void *ud, int *rc,
			       char *err, size_t errlen)
{
	struct lm_image *img = NULL;
	p.width = p.height = SIZE;
	p.visibility = LM_VIS_RAYTRACE;
	p.vpl_set = w->v;
	p.vpls = w->v->count;
	*rc = lm_render(w->s, w->b, &p, &img, st, fn, ud, err, errlen);
	return img;
}

/* lm_oracle_visibility against the oracle's rows: an entry is non-zero
 * exactly where the sparse query says visible, on cornell's points. */
LM_TEST(completion_oracle_visibility_matches_rows)
{
	char err[512] = "";
	struct world w;
	LM_CHECK(world_open(&w, "cornell", 400, err, sizeof(err)) == 0, "%s", err);
	struct lm_gbuffer *g = lm_gbuffer_create(w.s, w.b, NULL, NULL, 32, 32, err, sizeof(err));
	struct lm_oracle_desc d = { .visibility = LM_VIS_RAYTRACE, .scene = w.s, .bvh = w.b,
				    .dmin = lm_scene_default_dmin(w.s) };
	struct lm_oracle *o = g ? lm_oracle_create(&d, err, sizeof(err)) : NULL;
	LM_CHECK(o && lm_oracle_set_gbuffer(o, g) == 0 &&
			 lm_oracle_set_vpls(o, w.v->vpls, w.v->count) == 0,
		 "oracle: %s", err);
	uint32_t pix[16];
	size_t n = w.v->count, np = 0;
	for (uint32_t i = 0; i < g->count && np < 16; i += 61)
		if (g->valid[i])
			pix[np++] = i;
	float *rows = malloc(np * n * 3 * sizeof(float));
	uint32_t *qp = malloc(np * n * sizeof(uint32_t)), *qv = malloc(np * n * sizeof(uint32_t));
	uint8_t *vis = malloc(np * n);
	LM_CHECK(rows && qp && qv && vis && lm_oracle_rows(o, pix, np, rows) == 0, "rows");
	for (size_t k = 0; k < np; k++)
		for (size_t j = 0; j < n; j++) {
			qp[k * n + j] = pix[k];
			qv[k * n + j] = (uint32_t)j;
		}
	LM_CHECK(lm_oracle_visibility(o, qp, qv, np * n, vis) == 0, "visibility");
	size_t differ = 0, seen = 0;
	for (size_t e = 0; e < np * n; e++) {
		const float *r = &rows[3 * e];
		int lit = r[0] > 0 || r[1] > 0 || r[2] > 0;
		differ += lit != vis[e];
		seen += vis[e];
	}
	LM_NOTE("%zu entries, %zu visible, %zu differ", np * n, seen, differ);
	LM_CHECK(seen > 0 && seen < np * n, "visible %zu of %zu: no shadows to test", seen, np * n);
	LM_CHECK(differ == 0, "%zu of %zu entries differ from the rows", differ, np * n);
	qp[0] = (uint32_t)g->count;
	LM_CHECK(lm_oracle_visibility(o, qp, qv, 1, vis) == -ERANGE, "a point out of range");
	free(rows);
	free(qp);
	free(qv);
	free(vis);
	lm_oracle_destroy(o);
	lm_gbuffer_free(g);
	world_close(&w);
}

/* At sample_fraction 1 every lit entry is traced: the image is MRCS's
 * with the same representatives (the same seed), to float rounding. */
LM_TEST(completion_full_sampling_is_mrcs)
{
	char err[512] = "";
	struct world w;
	int rc;
	LM_CHECK(world_open(&w, "cornell", 3000, err, sizeof(err)) == 0, "%s", err);
	struct lm_render_params p = { .method = LM_METHOD_MRCS, .seed = 3, .rows = 64,
				      .columns = 200, .slices = 30, .passes = 2,
				      .preview_columns = -1 };
	struct lm_render_stats sm, sc;
	struct lm_image *a = render(&w, p, &sm, NULL, NULL, &rc, err, sizeof(err));
	LM_CHECK(a && rc == 0, "mrcs: %s", err);
	p.method = LM_METHOD_COMPLETION;
	p.sample_fraction = 1;
	struct lm_image *b = render(&w, p, &sc, NULL, NULL, &rc, err, sizeof(err));
	LM_CHECK(b && rc == 0, "completion: %s", err);
	double e = lm_image_rel_rms(b, a);
	size_t tr = sc.mc_traced_basis + sc.mc_traced_random + sc.mc_traced_adaptive;
	LM_NOTE("completion at 1 against mrcs: %.3g (traced %zu of %zu lit)", e, tr, sc.mc_lit);
	LM_CHECK(e < 1e-6, "completion at sample_fraction 1 differs from mrcs by %.3g", e);
	LM_CHECK(tr == sc.mc_lit && sc.mc_lit > 0, "traced %zu of %zu lit entries", tr, sc.mc_lit);
	LM_CHECK(sc.estimated_error == -1 && sm.estimated_error >= 0,
		 "estimated_error: completion %g (expected -1: not calibrated), mrcs %g",
		 sc.estimated_error, sm.estimated_error);
	lm_image_free(a);
	lm_image_free(b);
	world_close(&w);
}

/* The recovery's error falls with the sampled fraction: against MRCS with
 * the same representatives (what the recovery alone costs) and against
 * the reference (the same VPLs), means over three seeds, cornell 48x48. */
LM_TEST(completion_bias_falls_with_sampled_fraction)
{
	char err[512] = "";
	struct world w;
	int rc;
	LM_CHECK(world_open(&w, "cornell", 3000, err, sizeof(err)) == 0, "%s", err);
	struct lm_render_params rp = { .method = LM_METHOD_REFERENCE };
	struct lm_image *ref = render(&w, rp, NULL, NULL, NULL, &rc, err, sizeof(err));
	LM_CHECK(ref && rc == 0, "reference: %s", err);
	static const float frac[] = { 0.02f, 0.1f, 0.4f };
	enum { F = 3, S = 3 };
	double vs_mrcs[F] = { 0 }, vs_ref[F] = { 0 }, mrcs_ref = 0, sampled[F] = { 0 };
	for (int seed = 1; seed <= S; seed++) {
		struct lm_render_params p = { .method = LM_METHOD_MRCS, .seed = (uint64_t)seed,
					      .rows = 64, .columns = 300, .slices = 30,
					      .preview_columns = -1 };
		struct lm_image *m = render(&w, p, NULL, NULL, NULL, &rc, err, sizeof(err));
		LM_CHECK(m && rc == 0, "mrcs: %s", err);
		mrcs_ref += lm_image_rel_rms(m, ref) / S;
		for (int f = 0; f < F; f++) {
			struct lm_render_stats st;
			p.method = LM_METHOD_COMPLETION;
			p.sample_fraction = frac[f];
			struct lm_image *c = render(&w, p, &st, NULL, NULL, &rc, err, sizeof(err));
			LM_CHECK(c && rc == 0, "completion: %s", err);
			vs_mrcs[f] += lm_image_rel_rms(c, m) / S;
			vs_ref[f] += lm_image_rel_rms(c, ref) / S;
			sampled[f] += (double)(st.mc_traced_basis + st.mc_traced_random +
					       st.mc_traced_adaptive) / (double)st.mc_lit / S;
			lm_image_free(c);
		}
		lm_image_free(m);
	}
	for (int f = 0; f < F; f++)
		LM_NOTE("sample_fraction %.2f (traced %.1f %% of lit entries): %.4f against mrcs, "
			"%.4f against the reference (mrcs %.4f)", frac[f], 100 * sampled[f],
			vs_mrcs[f], vs_ref[f], mrcs_ref);
	for (int f = 1; f < F; f++)
		LM_CHECK(vs_mrcs[f] < 0.8 * vs_mrcs[f - 1] && sampled[f] > sampled[f - 1],
			 "the recovery's error did not fall: %.4f at %.2f, %.4f at %.2f",
			 vs_mrcs[f - 1], frac[f - 1], vs_mrcs[f], frac[f]);
	LM_CHECK(vs_ref[F - 1] < vs_ref[0], "error against the reference %.4f -> %.4f", vs_ref[0],
		 vs_ref[F - 1]);
	LM_CHECK(vs_ref[F - 1] < 1.5 * mrcs_ref, "at %.2f: %.4f, mrcs %.4f", frac[F - 1],
		 vs_ref[F - 1], mrcs_ref);
	lm_image_free(ref);
	world_close(&w);
}

struct prog {
	int images, cancel_after, bad_order, columns_images;
	double last;
	char stages[256];
};

static int on_progress(void *ud, const struct lm_progress *p)
{
	struct prog *g = ud;
	if (p->fraction + 1e-9 < g->last) {
		g->bad_order++;
		LM_NOTE("progress went back from %.4f to %.4f (%s)", g->last, p->fraction, p->stage);
	}
	g->last = p->fraction;
	if (!strstr(g->stages, p->stage) && strlen(g->stages) + strlen(p->stage) + 2 < 256) {
		strcat(g->stages, p->stage);
		strcat(g->stages, " ");
	}
	if (p->estimated_error >= 0 || (p->image && p->error_image))
		g->bad_order += 1000; /* no estimate, no error image, ever */
	if (p->image) {
		g->images++;
		if (!strcmp(p->stage, "columns"))
			g->columns_images++;
	}
	return g->cancel_after && g->columns_images >= g->cancel_after;
}

/* Progressive images within and between passes, progress in order, no
 * estimate on the way; a cancel after the first image of the columns
 * ends the render with -ECANCELED. */
LM_TEST(completion_progress_and_cancel)
{
	char err[512] = "";
	struct world w;
	int rc;
	LM_CHECK(world_open(&w, "cornell", 2000, err, sizeof(err)) == 0, "%s", err);
	struct lm_render_params p = { .method = LM_METHOD_COMPLETION, .seed = 1, .rows = 32,
				      .columns = 100, .slices = 40, .passes = 3,
				      .progress_interval = -1 };
	struct prog g = { 0 };
	struct lm_render_stats st;
	struct lm_image *img = render(&w, p, &st, on_progress, &g, &rc, err, sizeof(err));
	LM_NOTE("stages: %s; %d images (%d of columns), passes %zu", g.stages, g.images,
		g.columns_images, st.passes);
	LM_CHECK(img && rc == 0, "render: %s", err);
	LM_CHECK(g.bad_order == 0, "progress out of order or an estimate given (%d)", g.bad_order);
	LM_CHECK(st.passes == 3 && g.columns_images >= 3 * 9 && strstr(g.stages, "rows") &&
			 strstr(g.stages, "clustering") && strstr(g.stages, "done"),
		 "passes %zu, %d column images, stages %s", st.passes, g.columns_images, g.stages);
	lm_image_free(img);
	struct prog c = { .cancel_after = 1 };
	img = render(&w, p, &st, on_progress, &c, &rc, err, sizeof(err));
	lm_image_free(img);
	LM_CHECK(rc == -ECANCELED && c.columns_images == 1, "cancel: rc %d after %d images", rc,
		 c.columns_images);
	world_close(&w);
}

/* Shadow maps and target_error are refused with the reason; the method,
 * its parameters and no target_error are in /v1/params' description; the
 * job field parses. */
LM_TEST(completion_refusals_and_params)
{
	char err[512] = "", field[64] = "";
	struct lm_render_params p = { .method = LM_METHOD_COMPLETION,
				      .visibility = LM_VIS_SHADOWMAP };
	LM_CHECK(lm_render_params_resolve(&p, NULL, err, sizeof(err)) == -EINVAL &&
			 strstr(err, "visibility:") && strstr(err, "shadow map"),
		 "shadowmap: '%s'", err);
	struct lm_render_params q = { .method = LM_METHOD_COMPLETION, .target_error = 0.02 };
	LM_CHECK(lm_render_params_resolve(&q, NULL, err, sizeof(err)) == -EINVAL &&
			 strstr(err, "target_error:") && strstr(err, "bias"),
		 "target_error: '%s'", err);
	struct lmd_jobspec js;
	const char *bad = "{\"scene\": \"cornell\", \"method\": \"completion\", "
			  "\"visibility\": \"shadowmap\"}";
	int rc = lmd_jobspec_parse(bad, strlen(bad), &js, field, sizeof(field), err, sizeof(err));
	LM_CHECK(rc != 0 && !strcmp(field, "visibility") && strstr(err, "shadow map"),
		 "job: rc %d field '%s' '%s'", rc, field, err);
	const char *ok = "{\"scene\": \"cornell\", \"method\": \"completion\", "
			 "\"sample_fraction\": 0.3, \"basis_rows\": 8}";
	rc = lmd_jobspec_parse(ok, strlen(ok), &js, field, sizeof(field), err, sizeof(err));
	LM_CHECK(rc == 0 && js.params.method == LM_METHOD_COMPLETION &&
			 fabsf(js.params.sample_fraction - 0.3f) < 1e-6 && js.params.basis_rows == 8,
		 "job: rc %d '%s'", rc, err);
	const char *range = "{\"scene\": \"cornell\", \"method\": \"completion\", "
			    "\"sample_fraction\": 2}";
	rc = lmd_jobspec_parse(range, strlen(range), &js, field, sizeof(field), err, sizeof(err));
	LM_CHECK(rc != 0 && !strcmp(field, "sample_fraction"), "range: rc %d field '%s' '%s'", rc,
		 field, err);
	json_t *d = lmd_jobspec_describe();
	size_t i;
	json_t *m;
	int found = 0;
	json_array_foreach(json_object_get(d, "methods"), i, m) {
		if (strcmp(json_string_value(json_object_get(m, "name")), "completion"))
			continue;
		json_t *mp = json_object_get(m, "params");
		found = json_object_get(mp, "sample_fraction") && json_object_get(mp, "basis_rows") &&
			json_object_get(mp, "adaptive_fraction") && json_object_get(mp, "columns") &&
			!json_object_get(mp, "target_error");
	}
	json_decref(d);
	LM_CHECK(found, "completion and its parameters not in the description");
	char out[4096];
	rc = lm_test_run_cli("render cornell --method completion --visibility shadowmap "
			     "--width 8 --height 8 -o /dev/null.png",
			     out, sizeof(out));
	LM_CHECK(rc == 2 && strstr(out, "shadow map"), "cli: rc %d '%s'", rc, out);
}

#include "daemon_client.h"
#include <unistd.h>

/* lumatrixd: a completion job renders with progressive images and reports
 * what it sampled, its estimated_error null; a long one is cancelled while
 * it renders its columns; shadow maps are refused with 400 naming
 * visibility; GET /v1/params lists the method. */
LM_TEST(completion_daemon_job_progress_cancel)
{
	struct daemon d;
	struct resp r;
	char id[32], state[32], path[128];
	LM_CHECK(daemon_start(&d, "--job-threads", "1", NULL) == 0, "daemon did not start (see %s)",
		 d.log);
	const char *job = "{\"scene\":\"cornell\",\"method\":\"completion\",\"width\":48,"
			  "\"height\":48,\"vpls\":2000,\"rows\":40,\"columns\":100,\"slices\":20,"
			  "\"passes\":2,\"seed\":3}";
	LM_CHECK(post_job(&d, job, id, sizeof(id)) == 202, "POST");
	wait_job(&d, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "done"), "job %s ended %s", id, state);
	json_t *j = get_job(&d, id);
	LM_CHECK(j, "GET job");
	json_t *c = json_object_get(j, "completion"), *e = json_object_get(j, "estimated_error");
	double sf = json_real_value(json_object_get(c, "sampled_fraction"));
	LM_NOTE("sampled_fraction %.3f, rank_mean %.2f", sf,
		json_real_value(json_object_get(c, "rank_mean")));
	int ok = c && sf > 0 && sf <= 1 && e && json_is_null(e) &&
		 !strcmp(json_string_value(json_object_get(json_object_get(j, "params"), "visibility")),
			 "raytrace");
	json_decref(j);
	LM_CHECK(ok, "job document: completion, estimated_error null, visibility raytrace");
	snprintf(path, sizeof(path), "/v1/jobs/%s/image.png", id);
	LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 is_png(&r),
		 "image.png: %d", r.status);
	const char *ver = header(&r, "X-Image-Version");
	int v = ver ? atoi(ver) : 0;
	resp_free(&r);
	LM_CHECK(v >= 3, "X-Image-Version %d: no progressive images", v);
	const char *bad = "{\"scene\":\"cornell\",\"method\":\"completion\","
			  "\"visibility\":\"shadowmap\"}";
	LM_CHECK(http(d.port, "POST", "/v1/jobs", bad, strlen(bad), NULL, 10, &r) == 0 &&
			 r.status == 400 && strstr(r.body, "visibility") && strstr(r.body, "shadow map"),
		 "shadowmap: %d %s", r.status, r.body);
	resp_free(&r);
	LM_CHECK(http(d.port, "GET", "/v1/params", NULL, 0, NULL, 10, &r) == 0 && r.status == 200 &&
			 strstr(r.body, "\"completion\"") && strstr(r.body, "sample_fraction"),
		 "/v1/params: %d", r.status);
	resp_free(&r);
	const char *big = "{\"scene\":\"cornell\",\"method\":\"completion\",\"width\":192,"
			  "\"height\":192,\"vpls\":20000,\"passes\":1000,\"seed\":4}";
	LM_CHECK(post_job(&d, big, id, sizeof(id)) == 202, "POST big");
	snprintf(path, sizeof(path), "/v1/jobs/%s", id);
	int cols = 0;
	for (double t0 = now_s(); now_s() - t0 < 300 && !cols; usleep(50000)) {
		LM_CHECK(http(d.port, "GET", path, NULL, 0, NULL, 10, &r) == 0, "GET");
		cols = strstr(r.body, "\"stage\":\"columns\"") != NULL;
		resp_free(&r);
	}
	LM_CHECK(cols, "the big job never reached its columns");
	LM_CHECK(http(d.port, "DELETE", path, NULL, 0, NULL, 10, &r) == 0 && r.status == 200,
		 "DELETE");
	resp_free(&r);
	wait_job(&d, id, 120, state, sizeof(state));
	LM_CHECK(!strcmp(state, "cancelled"), "cancelled job ended %s", state);
	LM_CHECK(daemon_stop(&d, 10) == 0, "daemon did not exit cleanly");
}
