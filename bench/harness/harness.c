/* harness.c -- the measuring harness of the benchmarks (harness.h: what
 * is measured and how). */
#include "harness.h"
#include "oracle.h"
#include "util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

double cpu_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int bench_scene_open(const char *name, struct lm_render_params *p, struct lm_scene **scene,
		     struct lm_bvh **bvh, struct lm_vpl_set **vpls, char *err, size_t errlen)
{
	*bvh = NULL;
	*vpls = NULL;
	if (!(*scene = lm_scene_open(name, NULL, err, errlen)) ||
	    !(*bvh = lm_bvh_create(*scene, err, errlen)))
		return -1;
	struct lm_vpl_params vp = { .count = p->vpls, .seed = 1 };
	if (!(*vpls = lm_vpl_trace(*scene, *bvh, &vp, err, errlen)))
		return -1;
	p->vpl_set = *vpls;
	return 0;
}

void bench_scene_close(struct lm_scene *scene, struct lm_bvh *bvh, struct lm_vpl_set *vpls)
{
	lm_vpl_set_free(vpls);
	lm_bvh_destroy(bvh);
	lm_scene_free(scene);
}

struct lm_image *bench_reference(const struct lm_scene *scene, const struct lm_bvh *bvh,
				 const struct lm_render_params *p, const char *path,
				 double *t_cpu, double *t_wall, char *err, size_t errlen)
{
	struct lm_image *ref = NULL;
	struct stat st;
	if (t_cpu)
		*t_cpu = -1;
	if (t_wall)
		*t_wall = -1;
	if (path && stat(path, &st) == 0)
		return lm_image_read_exr(path, err, errlen);
	double c0 = cpu_now(), w0 = lm_now();
	struct lm_render_params rp = *p;
	rp.method = LM_METHOD_REFERENCE;
	rp.target_error = 0;
	rp.alternate = 0;
	if (lm_render(scene, bvh, &rp, &ref, NULL, NULL, NULL, err, errlen))
		return NULL;
	if (t_cpu)
		*t_cpu = cpu_now() - c0;
	if (t_wall)
		*t_wall = lm_now() - w0;
	struct lm_exr_options raw = { .compression = LM_EXR_NONE };
	if (path && lm_image_write_exr(ref, path, &raw, err, errlen)) {
		lm_image_free(ref);
		return NULL;
	}
	return ref;
}

double truth_error(const struct truth *t, const struct lm_image *img, double *se)
{
	double sd = 0, sr = 0;
	for (size_t i = 0; i < t->k; i++)
		for (int c = 0; c < 3; c++) {
			double r = t->rgb[3 * i + c], d = img->rgb[3 * (size_t)t->pix[i] + c] - r;
			sd += d * d;
			sr += r * r;
		}
	double q = sr > 0 ? sd / sr : 0, v = 0;
	for (size_t i = 0; i < t->k && se; i++) {
		double di = 0, ri = 0;
		for (int c = 0; c < 3; c++) {
			double r = t->rgb[3 * i + c], d = img->rgb[3 * (size_t)t->pix[i] + c] - r;
			di += d * d;
			ri += r * r;
		}
		v += (di - q * ri) * (di - q * ri);
	}
	if (se) {
		double mr = sr / t->k, var_q = v / ((double)t->k * (t->k - 1)) / (mr * mr);
		*se = q > 0 ? sqrt(var_q) / (2 * sqrt(q)) : 0;
	}
	return sqrt(q);
}

/* A pixel's squared error and index, for the order of bench_trimmed_error. */
struct sq_px {
	double se;
	size_t i;
};

static int by_error_desc(const void *a, const void *b)
{
	const struct sq_px *x = a, *y = b;
	if (!isnan(x->se) != !isnan(y->se)) /* a NaN first: the worst */
		return isnan(x->se) ? -1 : 1;
	if (x->se != y->se && !isnan(x->se))
		return x->se > y->se ? -1 : 1;
	return x->i < y->i ? -1 : x->i > y->i;
}

double bench_trimmed_error(const double *se, const double *rn, size_t n, double *rms)
{
	double sd = 0, sr = 0;
	for (size_t i = 0; i < n; i++) {
		sd += se[i];
		sr += rn[i];
	}
	if (rms)
		*rms = sr > 0 ? sqrt(sd / sr) : 0;
	size_t drop = (size_t)floor((double)n / 100 + 0.5);
	if (drop < 1)
		drop = 1;
	struct sq_px *o = n >= 2 ? malloc(n * sizeof(*o)) : NULL;
	if (!o)
		return n >= 2 ? -1 : 0;
	for (size_t i = 0; i < n; i++)
		o[i] = (struct sq_px){ se[i], i };
	qsort(o, n, sizeof(*o), by_error_desc);
	sd = sr = 0; /* summed again over the pixels left, not subtracted */
	for (size_t k = drop; k < n; k++) {
		sd += se[o[k].i];
		sr += rn[o[k].i];
	}
	free(o);
	return sr > 0 ? sqrt(sd / sr) : 0;
}

/* One pixel's squared error and squared norm: its RGB a against the
 * reference's r. */
static void pixel_sq(const float *a, const double *r, double *se, double *rn)
{
	*se = *rn = 0;
	for (int c = 0; c < 3; c++) {
		double d = (double)a[c] - r[c];
		*se += d * d;
		*rn += r[c] * r[c];
	}
}

double truth_error_trimmed(const struct truth *t, const struct lm_image *img)
{
	double *se = malloc((t->k ? t->k : 1) * sizeof(double)),
	       *rn = malloc((t->k ? t->k : 1) * sizeof(double)), e = -1;
	if (se && rn) {
		for (size_t i = 0; i < t->k; i++)
			pixel_sq(img->rgb + 3 * (size_t)t->pix[i], t->rgb + 3 * i, se + i, rn + i);
		e = bench_trimmed_error(se, rn, t->k, NULL);
	}
	free(se);
	free(rn);
	return e;
}

double image_error_trimmed(const struct lm_image *img, const struct lm_image *ref)
{
	if (!img || !ref || img->width != ref->width || img->height != ref->height)
		return -1;
	size_t n = (size_t)img->width * img->height;
	double *se = malloc((n ? n : 1) * sizeof(double));
	double *rn = malloc((n ? n : 1) * sizeof(double)), e = -1;
	if (se && rn) {
		for (size_t i = 0; i < n; i++) {
			double r[3] = { ref->rgb[3 * i], ref->rgb[3 * i + 1], ref->rgb[3 * i + 2] };
			pixel_sq(img->rgb + 3 * i, r, se + i, rn + i);
		}
		e = bench_trimmed_error(se, rn, n, NULL);
	}
	free(se);
	free(rn);
	return e;
}

const double bench_levels[3] = { 0.05, 0.02, 0.01 };

int bench_levels_progress(void *ud, const struct lm_progress *p)
{
	struct levels_watch *w = ud;
	int final = p->stage && !strcmp(p->stage, "done");
	if (!p->image || bench_finished_passes(p->pass, final) < 1)
		return 0;
	double c0 = cpu_now(), t = c0 - w->t0 - w->excluded;
	double e = w->t ? truth_error(w->t, p->image, NULL) : lm_image_rel_rms(p->image, w->ref);
	for (int k = 0; k < 3; k++)
		if (w->reached[k] < 0 && e < bench_levels[k])
			w->reached[k] = t;
	w->excluded += cpu_now() - c0;
	return 0;
}

void bench_trim_text(double trim, char *buf, size_t len)
{
	size_t m = strlen(buf);
	if (trim >= 0 && m < len)
		snprintf(buf + m, len - m,
			 " (%.5f without the 1 %% of pixels of largest squared error)", trim);
}

void bench_print_time(double t)
{
	if (t < 0)
		printf("%8s", "-");
	else
		printf("%8.2f", t);
}

int bench_finished_passes(int pass, int final)
{
	if (final)
		return pass > 0 ? pass : 1;
	return pass >= 2 ? pass - 1 : 0;
}

int bench_equal_time_text(const struct equal_time *e, char *buf, size_t len)
{
	int n = bench_finished_passes(e->pass, e->final);
	if (e->final) {
		snprintf(buf, len, "at %.2f CPU s true %.5f", e->t, e->err);
		bench_trim_text(e->trim, buf, len);
		return n;
	}
	if (n >= 1) {
		snprintf(buf, len, "pass %d unfinished at the equal time: its last finished pass, "
			 "%d, ended at %.2f CPU s",
			 e->pass, n, e->t_start);
		return n;
	}
	const char *no = "no finished pass by the equal time";
	if (e->pass < 0)
		snprintf(buf, len, "no image by the equal time %.2f CPU s", e->budget);
	else if (e->pass == 0)
		snprintf(buf, len, "%s %.2f CPU s (a preview only)", no, e->budget);
	else if (e->share >= 0)
		snprintf(buf, len, "%s %.2f CPU s (pass 1 %.0f %% done)", no, e->budget,
			 100 * fmin(e->share, 1.0));
	else if (e->t_start >= 0 && e->t_end > e->t_start)
		snprintf(buf, len, "%s %.2f CPU s (pass 1 %.0f %% done by CPU time: begun at %.2f, "
			 "ended at %.2f CPU s)",
			 no, e->budget,
			 100 * fmin((e->budget - e->t_start) / (e->t_end - e->t_start), 1.0),
			 e->t_start, e->t_end);
	else
		snprintf(buf, len, "%s %.2f CPU s (pass 1 begun at %.2f CPU s, not ended within the "
			 "run)",
			 no, e->budget, e->t_start);
	return 0;
}

/* The pixels' gather points' rows summed over the VPLs, resolved. */
static int truth_build(struct lm_oracle *o, const struct lm_gbuffer *g, size_t nvpl, size_t k,
		       struct truth *t, char *err, size_t errlen)
{
	size_t npix = (size_t)g->width * g->height;
	float *src = calloc(g->count * 3, sizeof(float)), *dst = malloc(npix * 3 * sizeof(float));
	float *em = malloc(npix * 3 * sizeof(float));
	uint32_t *pts = NULL;
	float *rows = malloc(64 * nvpl * 3 * sizeof(float));
	size_t np = 0;
	lm_rng rng;
	t->k = k;
	t->pix = malloc(k * sizeof(uint32_t));
	t->rgb = malloc(3 * k * sizeof(double));
	if (!src || !dst || !em || !rows || !t->pix || !t->rgb) {
		snprintf(err, errlen, "out of memory");
		return -1;
	}
	/* k draws with replacement (k may pass the pixel count): their gather
	 * points, a pixel's as often as it is drawn */
	lm_rng_seed(&rng, 0x7e57u, 0x9u);
	for (size_t i = 0; i < k; i++) {
		uint32_t p = lm_rng_below(&rng, (uint32_t)npix);
		t->pix[i] = p;
		np += 1 + g->extra[p + 1] - g->extra[p];
	}
	if (!(pts = malloc((np ? np : 1) * sizeof(uint32_t)))) {
		snprintf(err, errlen, "out of memory");
		return -1;
	}
	np = 0;
	for (size_t i = 0; i < k; i++) {
		uint32_t p = t->pix[i];
		pts[np++] = p;
		for (uint32_t e = g->extra[p]; e < g->extra[p + 1]; e++)
			pts[np++] = e;
	}
	for (size_t b = 0; b < np; b += 64) {
		size_t m = np - b < 64 ? np - b : 64;
		int rc = lm_oracle_rows(o, pts + b, m, rows);
		if (rc) {
			snprintf(err, errlen, "rows failed (%d)", rc);
			return -1;
		}
		for (size_t r = 0; r < m; r++)
			for (int c = 0; c < 3; c++) {
				double s = 0;
				for (size_t j = 0; j < nvpl; j++)
					s += rows[(r * nvpl + j) * 3 + c];
				src[3 * (size_t)pts[b + r] + c] = (float)s;
			}
	}
	lm_gbuffer_resolve(g, src, dst);
	lm_gbuffer_resolve(g, g->emission, em);
	for (size_t i = 0; i < k; i++)
		for (int c = 0; c < 3; c++)
			t->rgb[3 * i + c] = (double)em[3 * (size_t)t->pix[i] + c] +
					    dst[3 * (size_t)t->pix[i] + c];
	free(src);
	free(dst);
	free(em);
	free(pts);
	free(rows);
	return 0;
}

/* CPU seconds of the reference, from its first share f of the columns. */
static double reference_time(struct lm_oracle *o, size_t nvpl, double f)
{
	size_t m = (size_t)ceil(f * nvpl);
	uint32_t idx[16];
	float w[48];
	for (int k = 0; k < 48; k++)
		w[k] = 1.0f;
	double t = cpu_now();
	lm_oracle_clear(o);
	for (size_t j = 0; j < m; j += 16) {
		size_t b = m - j < 16 ? m - j : 16;
		for (size_t k = 0; k < b; k++)
			idx[k] = (uint32_t)(j + k);
		lm_oracle_add_columns(o, idx, w, b);
	}
	return (cpu_now() - t) * (double)nvpl / (double)m;
}

int bench_setup_open(struct bench_setup *b, const char *scene, struct lm_render_params *p,
		     size_t k, double ref_fraction, char *err, size_t errlen)
{
	memset(b, 0, sizeof(*b));
	if (bench_scene_open(scene, p, &b->scene, &b->bvh, &b->vpls, err, errlen))
		return -1;
	b->resolved = *p;
	struct lm_render_params *r = &b->resolved;
	if (lm_render_params_resolve(r, b->scene, err, errlen))
		return -1;
	if (!(b->gbuf = lm_gbuffer_create_spp(b->scene, b->bvh, NULL, NULL, r->width, r->height,
					      r->spp, err, errlen)))
		return -1;
	struct lm_oracle_desc od = { .visibility = LM_VIS_RAYTRACE, .scene = b->scene,
				     .bvh = b->bvh, .dmin = r->dmin };
	struct lm_oracle *o = lm_oracle_create(&od, err, errlen);
	int rc = -1;
	if (!o || lm_oracle_set_gbuffer(o, b->gbuf) ||
	    lm_oracle_set_vpls(o, b->vpls->vpls, b->vpls->count))
		goto out;
	double t = cpu_now();
	if (truth_build(o, b->gbuf, b->vpls->count, k, &b->truth, err, errlen))
		goto out;
	b->t_truth = cpu_now() - t;
	b->t_ref = reference_time(o, b->vpls->count, ref_fraction);
	b->rays_ref = (double)b->vpls->count * b->gbuf->samples;
	rc = 0;
out:
	lm_oracle_destroy(o);
	return rc;
}

void bench_setup_close(struct bench_setup *b)
{
	free(b->truth.pix);
	free(b->truth.rgb);
	lm_gbuffer_free(b->gbuf);
	bench_scene_close(b->scene, b->bvh, b->vpls);
	memset(b, 0, sizeof(*b));
}
