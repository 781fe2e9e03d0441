/* bench_anim.c -- an animation's frames by tensor, per-frame MRCS and
 * brute force: `bench_anim SCENE [--frames A:B] [--width W] [--height H]
 * [--vpls N] [--rows R] [--columns K] [--seeds S]`.
 *
 * Per seed (the VPLs stay those of seed 1, vpl_seed; the sampling's seed
 * varies): the reference (method reference, every VPL, once), the tensor
 * at K clusters, per-frame MRCS with as many shadow maps (the tensor's
 * columns over the frames, per frame), and per-frame MRCS at equal time
 * (time per frame fitted as a + b columns through the equal-maps run and
 * one at 4x its columns (at most half the VPLs: MRCS near every light is
 * another regime), solved for the tensor's time, one secant step more
 * where that run is off by over 10 %: a secant on close
 * columns was ill-conditioned where per-frame work that does not scale
 * with columns dominates).  Prints, per method, the
 * time per frame (CPU seconds of the process, all threads), the mean and worst per-frame error (relative RMS
 * against the frame's reference) and the flicker (lm_frames_flicker),
 * medians over the seeds, and the ratios the targets name.
 */
#include "cli_args.h"
#include "frames.h"
#include "image.h"
#include "render.h"
#include "scene.h"
#include "util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define MAXF 200

struct seq {
	int n;
	struct lm_image *img[MAXF];
};

static int keep(void *ud, const struct lm_frame_out *f)
{
	struct seq *s = ud;
	if (s->n >= MAXF)
		return 1;
	struct lm_image *c = lm_image_create(f->image->width, f->image->height);
	if (!c)
		return 1;
	memcpy(c->rgb, f->image->rgb, (size_t)c->width * c->height * 3 * sizeof(float));
	s->img[s->n++] = c;
	return 0;
}

static void seq_free(struct seq *s)
{
	for (int i = 0; i < s->n; i++)
		lm_image_free(s->img[i]);
	s->n = 0;
}

struct run {
	double t_frame, err, worst, flicker;
	size_t maps;
};

/* The process's CPU seconds (every thread's): on 2 cores shared by
 * several sessions, wall time measures the neighbours' load as much as
 * the work. */
static double cpu_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
	return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int run_one(const struct lm_scene *sc, struct lm_render_params p, const struct seq *ref,
		   struct run *out, struct seq *keep_seq)
{
	char err[512] = "";
	struct seq s = { 0 };
	struct lm_render_stats st;
	double t = cpu_now();
	if (lm_render_frames(sc, &p, keep, NULL, &s, &st, err, sizeof(err))) {
		fprintf(stderr, "bench_anim: %s: %s\n", lm_method_name(p.method), err);
		seq_free(&s);
		return -1;
	}
	out->t_frame = (cpu_now() - t) / s.n;
	out->maps = st.columns;
	out->err = out->worst = 0;
	for (int f = 0; ref && f < s.n; f++) {
		double e = lm_image_rel_rms(s.img[f], ref->img[f]);
		out->err += e / s.n;
		out->worst = fmax(out->worst, e);
	}
	out->flicker = ref ? lm_frames_flicker((const struct lm_image *const *)s.img,
					       (const struct lm_image *const *)ref->img, s.n)
			   : 0;
	if (keep_seq)
		*keep_seq = s;
	else
		seq_free(&s);
	return 0;
}

static int cmp_d(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y;
}

static double med(double *v, int n)
{
	qsort(v, (size_t)n, sizeof(*v), cmp_d);
	return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static void report(const char *name, struct run *r, int n)
{
	double t[64], e[64], w[64], f[64], m[64];
	for (int i = 0; i < n; i++)
		t[i] = r[i].t_frame, e[i] = r[i].err, w[i] = r[i].worst, f[i] = r[i].flicker,
		m[i] = (double)r[i].maps;
	printf("%-26s %8.3f cpu s/frame  error %.4f (worst frame %.4f)  flicker %.4f  %6.0f shadow maps\n",
	       name, med(t, n), med(e, n), med(w, n), med(f, n), med(m, n));
}

int main(int argc, char **argv)
{
	const char *scene = NULL;
	long w = 160, h = 120, vpls = 4000, rows = 64, cols = 200, seeds = 3, fa = 0, fb = -1;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : "";
		long *dst = !strcmp(a, "--width") ? &w : !strcmp(a, "--height") ? &h
			  : !strcmp(a, "--vpls") ? &vpls : !strcmp(a, "--rows") ? &rows
			  : !strcmp(a, "--columns") ? &cols : !strcmp(a, "--seeds") ? &seeds
			  : !strcmp(a, "--first") ? &fa : !strcmp(a, "--last") ? &fb : NULL;
		if (dst) {
			if (lm_cli_parse_long("bench_anim", a, v, dst == &fb ? -1 : dst == &fa ? 0 : 1,
					      dst == &seeds ? 64 : 10000000, dst))
				return 2;
			i++;
		} else if (a[0] != '-' && !scene) {
			scene = a;
		} else {
			fprintf(stderr, "usage: bench_anim SCENE [--width W] [--height H] [--vpls N] "
					"[--rows R] [--columns K] [--seeds S] [--first A] [--last B]\n");
			return 2;
		}
	}
	if (!scene) {
		fprintf(stderr, "bench_anim: a scene, please (anim, temple_anim)\n");
		return 2;
	}
	char err[512] = "";
	struct lm_scene *sc = lm_scene_open(scene, NULL, err, sizeof(err));
	if (!sc) {
		fprintf(stderr, "bench_anim: %s\n", err);
		return 1;
	}
	struct lm_render_params p = { .width = (int)w, .height = (int)h, .spp = 1,
				      .vpls = (size_t)vpls, .vpl_seed = 1, .seed = 1,
				      .rows = (int)rows, .visibility = LM_VIS_RAYTRACE,
				      .preview_columns = -1, .frame_start = (int)fa,
				      .frame_end = (int)fb, .frame_end_set = 1 };
	struct seq ref = { 0 };
	struct run rr, rt[64], rm[64], rq[64];
	double fit_a[64], fit_b[64];
	p.method = LM_METHOD_REFERENCE;
	if (run_one(sc, p, NULL, &rr, &ref))
		return 1;
	int F = ref.n;
	printf("%s: %d frames %ldx%ld, %ld VPLs (seed 1), rows %ld, tensor %ld clusters, %ld seeds\n",
	       scene, F, w, h, vpls, rows, cols, seeds);
	for (int s = 0; s < seeds; s++) {
		p.seed = (uint64_t)(1 + s);
		p.method = LM_METHOD_TENSOR;
		p.columns = (int)cols;
		if (run_one(sc, p, &ref, &rt[s], NULL))
			return 1;
		p.method = LM_METHOD_MRCS;
		p.columns = (int)((rt[s].maps + F - 1) / F);
		if (run_one(sc, p, &ref, &rm[s], NULL))
			return 1;
		/* equal time: time per frame = a + b columns, fitted through the
		 * equal-maps run and one at 4x its columns (a: the per-frame work
		 * that does not scale with columns -- pose, BVH, G-buffer, rows),
		 * solved for the tensor's time; clamped to 1 .. the VPLs */
		double c0 = p.columns, t0 = rm[s].t_frame, c1 = fmax(c0 + 1, fmin(4 * c0, vpls / 2.0));
		p.columns = (int)c1;
		struct run r4;
		if (run_one(sc, p, &ref, &r4, NULL))
			return 1;
		double t1 = r4.t_frame, b = c1 > c0 ? (t1 - t0) / (c1 - c0) : 0, a = t0 - b * c0;
		double ceq = b > 0 ? (rt[s].t_frame - a) / b : c1;
		fit_a[s] = a, fit_b[s] = b;
		p.columns = (int)fmax(1, fmin(ceq, vpls / 2.0));
		if (run_one(sc, p, &ref, &rq[s], NULL))
			return 1;
		/* off by more than 10 %: one secant step through the nearer of
		 * the fit's points */
		double c2 = p.columns, t2 = rq[s].t_frame;
		if (fabs(t2 - rt[s].t_frame) > 0.1 * rt[s].t_frame) {
			double cn = fabs(t1 - rt[s].t_frame) < fabs(t0 - rt[s].t_frame) ? c1 : c0;
			double tn = cn == c1 ? t1 : t0;
			double c3 = t2 != tn ? c2 + (rt[s].t_frame - t2) * (c2 - cn) / (t2 - tn) : c2;
			p.columns = (int)fmax(1, fmin(c3, vpls / 2.0));
			if (p.columns != (int)c2 && run_one(sc, p, &ref, &rq[s], NULL))
				return 1;
		}
		fprintf(stderr, "seed %d: mrcs time/frame = %.3f + %.5f columns (%g: %.3f s, %g: %.3f s); "
				"tensor %.3f s -> %d columns, %.3f s\n", s + 1, a, b, c0, t0, c1, r4.t_frame,
			rt[s].t_frame, p.columns, rq[s].t_frame);
		fprintf(stderr, "seed %d done\n", s + 1);
	}
	report("reference (brute force)", &rr, 1);
	report("tensor", rt, (int)seeds);
	report("mrcs, equal shadow maps", rm, (int)seeds);
	report("mrcs, equal time", rq, (int)seeds);
	printf("mrcs time per frame fitted as a + b columns: a %.3f s, b %.3f ms a column (medians)\n",
	       med(fit_a, (int)seeds), 1e3 * med(fit_b, (int)seeds));
	double et[64], em[64], eq[64], ft[64], fm[64], fq[64];
	for (int s = 0; s < seeds; s++)
		et[s] = rt[s].err, em[s] = rm[s].err, eq[s] = rq[s].err, ft[s] = rt[s].flicker,
		fm[s] = rm[s].flicker, fq[s] = rq[s].flicker;
	double tt[64];
	for (int s = 0; s < seeds; s++)
		tt[s] = rt[s].t_frame;
	printf("speed-up of tensor over brute force per frame: %.1fx\n", rr.t_frame / med(tt, (int)seeds));
	printf("mrcs / tensor at equal shadow maps: error %.2fx, flicker %.2fx\n",
	       med(em, (int)seeds) / med(et, (int)seeds), med(fm, (int)seeds) / med(ft, (int)seeds));
	printf("mrcs / tensor at equal time: error %.2fx, flicker %.2fx (targets: 1.5x, 3x)\n",
	       med(eq, (int)seeds) / med(et, (int)seeds), med(fq, (int)seeds) / med(ft, (int)seeds));
	seq_free(&ref);
	lm_scene_free(sc);
	return 0;
}
