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

/* The arguments, by the option table (cli_args.h): the render quantities
 * with params.h's ranges.  Returns 0, 1 (--help: exit 0) or 2 (printed). */
static int bench_args(int argc, char **argv, const char **scene, struct lm_render_params *p,
		      int *seeds)
{
	const struct lm_cli_opt opts[] = {
		{ "SCENE", LM_CLI_TEXT, 0, 0, scene, NULL, NULL, "anim, temple_anim or a file" },
		{ "--width", LM_CLI_INT, 0, 0, &p->width, "width", NULL, NULL },
		{ "--height", LM_CLI_INT, 0, 0, &p->height, "height", NULL, NULL },
		{ "--vpls", LM_CLI_SIZE, 0, 0, &p->vpls, "vpls", NULL, NULL },
		{ "--rows", LM_CLI_INT, 0, 0, &p->rows, "rows", NULL, NULL },
		{ "--columns", LM_CLI_INT, 0, 0, &p->columns, "clusters", NULL,
		  "the tensor's clusters" },
		{ "--seeds", LM_CLI_INT, 1, 64, seeds, NULL, NULL, "method seeds" },
		{ "--first", LM_CLI_INT, 0, 0, &p->frame_start, "frame_start", NULL, "first frame" },
		{ "--last", LM_CLI_INT, 0, 0, &p->frame_end, "frame_end", NULL,
		  "last frame (-1: the animation's)" },
	};
	const struct lm_cli_program pg = { "bench_anim", "SCENE [options]", opts,
					   sizeof(opts) / sizeof(opts[0]), NULL };
	int rc = lm_cli_opts_parse(&pg, argc, argv);
	if (rc)
		return rc < 0 ? 2 : 1;
	if (!*scene) {
		fprintf(stderr, "bench_anim: a scene, please (anim, temple_anim)\n");
		return 2;
	}
	return 0;
}

/* Seed s's runs against the reference ref of F frames: the tensor at
 * cols clusters, MRCS at its shadow maps, MRCS at equal time (fitted as
 * a + b columns, *fa and *fb).  Returns 0, or 1 on a failed render. */
static int seed_runs(const struct lm_scene *sc, struct lm_render_params p, const struct seq *ref,
		     int s, int cols, struct run *rt, struct run *rm, struct run *rq, double *fa,
		     double *fb)
{
	int F = ref->n;
	double vpls = (double)p.vpls;
	p.seed = (uint64_t)(1 + s);
	p.method = LM_METHOD_TENSOR;
	p.columns = cols;
	if (run_one(sc, p, ref, rt, NULL))
		return 1;
	p.method = LM_METHOD_MRCS;
	p.columns = (int)((rt->maps + F - 1) / F);
	if (run_one(sc, p, ref, rm, NULL))
		return 1;
	/* equal time: time per frame = a + b columns, fitted through the
	 * equal-maps run and one at 4x its columns (a: the per-frame work
	 * that does not scale with columns -- pose, BVH, G-buffer, rows),
	 * solved for the tensor's time; clamped to 1 .. the VPLs */
	double c0 = p.columns, t0 = rm->t_frame, c1 = fmax(c0 + 1, fmin(4 * c0, vpls / 2.0));
	p.columns = (int)c1;
	struct run r4;
	if (run_one(sc, p, ref, &r4, NULL))
		return 1;
	double t1 = r4.t_frame, b = c1 > c0 ? (t1 - t0) / (c1 - c0) : 0, a = t0 - b * c0;
	double ceq = b > 0 ? (rt->t_frame - a) / b : c1;
	*fa = a, *fb = b;
	p.columns = (int)fmax(1, fmin(ceq, vpls / 2.0));
	if (run_one(sc, p, ref, rq, NULL))
		return 1;
	/* off by more than 10 %: one secant step through the nearer of
	 * the fit's points */
	double c2 = p.columns, t2 = rq->t_frame;
	if (fabs(t2 - rt->t_frame) > 0.1 * rt->t_frame) {
		double cn = fabs(t1 - rt->t_frame) < fabs(t0 - rt->t_frame) ? c1 : c0;
		double tn = cn == c1 ? t1 : t0;
		double c3 = t2 != tn ? c2 + (rt->t_frame - t2) * (c2 - cn) / (t2 - tn) : c2;
		p.columns = (int)fmax(1, fmin(c3, vpls / 2.0));
		if (p.columns != (int)c2 && run_one(sc, p, ref, rq, NULL))
			return 1;
	}
	fprintf(stderr, "seed %d: mrcs time/frame = %.3f + %.5f columns (%g: %.3f s, %g: %.3f s); "
			"tensor %.3f s -> %d columns, %.3f s\n", s + 1, a, b, c0, t0, c1, r4.t_frame,
		rt->t_frame, p.columns, rq->t_frame);
	fprintf(stderr, "seed %d done\n", s + 1);
	return 0;
}

/* The closing lines: each method's medians and the ratios the issue's
 * targets name. */
static void summary(const struct run *rr, struct run *rt, struct run *rm, struct run *rq,
		    double *fit_a, double *fit_b, int seeds)
{
	report("reference (brute force)", (struct run *)rr, 1);
	report("tensor", rt, seeds);
	report("mrcs, equal shadow maps", rm, seeds);
	report("mrcs, equal time", rq, seeds);
	printf("mrcs time per frame fitted as a + b columns: a %.3f s, b %.3f ms a column (medians)\n",
	       med(fit_a, seeds), 1e3 * med(fit_b, seeds));
	double et[64], em[64], eq[64], ft[64], fm[64], fq[64];
	for (int s = 0; s < seeds; s++)
		et[s] = rt[s].err, em[s] = rm[s].err, eq[s] = rq[s].err, ft[s] = rt[s].flicker,
		fm[s] = rm[s].flicker, fq[s] = rq[s].flicker;
	double tt[64];
	for (int s = 0; s < seeds; s++)
		tt[s] = rt[s].t_frame;
	printf("speed-up of tensor over brute force per frame: %.1fx\n", rr->t_frame / med(tt, seeds));
	printf("mrcs / tensor at equal shadow maps: error %.2fx, flicker %.2fx\n",
	       med(em, seeds) / med(et, seeds), med(fm, seeds) / med(ft, seeds));
	printf("mrcs / tensor at equal time: error %.2fx, flicker %.2fx (targets: 1.5x, 3x)\n",
	       med(eq, seeds) / med(et, seeds), med(fq, seeds) / med(ft, seeds));
}

int main(int argc, char **argv)
{
	const char *scene = NULL;
	int seeds = 3;
	struct lm_render_params p = { .width = 160, .height = 120, .spp = 1, .vpls = 4000,
				      .vpl_seed = 1, .seed = 1, .rows = 64, .columns = 200,
				      .visibility = LM_VIS_RAYTRACE, .preview_columns = -1,
				      .frame_start = 0, .frame_end = -1, .frame_end_set = 1 };
	int rc = bench_args(argc, argv, &scene, &p, &seeds);
	if (rc)
		return rc == 1 ? 0 : rc;
	char err[512] = "";
	struct lm_scene *sc = lm_scene_open(scene, NULL, err, sizeof(err));
	if (!sc) {
		fprintf(stderr, "bench_anim: %s\n", err);
		return 1;
	}
	int cols = p.columns;
	p.columns = 0;
	struct seq ref = { 0 };
	struct run rr, rt[64], rm[64], rq[64];
	double fit_a[64], fit_b[64];
	p.method = LM_METHOD_REFERENCE;
	if (run_one(sc, p, NULL, &rr, &ref))
		return 1;
	printf("%s: %d frames %dx%d, %zu VPLs (seed 1), rows %d, tensor %d clusters, %d seeds\n",
	       scene, ref.n, p.width, p.height, p.vpls, p.rows, cols, seeds);
	for (int s = 0; s < seeds; s++)
		if (seed_runs(sc, p, &ref, s, cols, &rt[s], &rm[s], &rq[s], &fit_a[s], &fit_b[s]))
			return 1;
	summary(&rr, rt, rm, rq, fit_a, fit_b, seeds);
	seq_free(&ref);
	lm_scene_free(sc);
	return 0;
}
