/* test_frames.c -- animations rendered frame by frame (frames.h) and the
 * tensor method (method_tensor.c): VPLs identified across frames, the
 * frame range, the tensor unbiased per frame on a still animation and no
 * worse than per-frame MRCS there, and, with motion, a bounded per-frame
 * error and less flicker than per-frame MRCS at an equal number of
 * shadow maps. */
#include "test.h"
#include "fixtures.h"

#include "anim.h"
#include "bvh.h"
#include "frames.h"
#include "image.h"
#include "util.h"
#include "vpl.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define MAXF 16

struct seq {
	int n;
	struct lm_image *img[MAXF];
	size_t maps[MAXF];
	double t_total[MAXF];
};

static void seq_free(struct seq *s)
{
	for (int i = 0; i < s->n; i++)
		lm_image_free(s->img[i]);
	memset(s, 0, sizeof(*s));
}

static int keep_frame(void *ud, const struct lm_frame_out *f)
{
	struct seq *s = ud;
	if (f->index != s->n || s->n >= MAXF)
		return 1;
	struct lm_image *c = lm_image_create(f->image->width, f->image->height);
	if (!c)
		return 1;
	memcpy(c->rgb, f->image->rgb, (size_t)c->width * c->height * 3 * sizeof(float));
	s->maps[s->n] = f->stats->columns;
	s->t_total[s->n] = f->stats->t_total;
	s->img[s->n++] = c;
	return 0;
}

static int render_seq(const struct lm_scene *sc, enum lm_method m, int w, int h, size_t vpls,
		      int rows, int columns, uint64_t seed, struct seq *out,
		      struct lm_render_stats *st, char *err, size_t errlen)
{
	struct lm_render_params p = { .method = m, .width = w, .height = h, .spp = 1,
				      .vpls = vpls, .seed = seed, .vpl_seed = 7, .rows = rows,
				      .columns = columns, .visibility = LM_VIS_RAYTRACE,
				      .preview_columns = -1, .frame_end = -1 };
	memset(out, 0, sizeof(*out));
	return lm_render_frames(sc, &p, keep_frame, NULL, out, st, err, errlen);
}

/* A still animation of n frames: no channels. */
static struct lm_anim *still_anim(int n)
{
	struct lm_anim *a = calloc(1, sizeof(*a));
	if (a) {
		a->frames = n;
		a->fps = 24;
	}
	return a;
}

static double mean_error(const struct seq *s, const struct seq *ref)
{
	double e = 0;
	for (int f = 0; f < s->n; f++)
		e += lm_image_rel_rms(s->img[f], ref->img[f]);
	return e / s->n;
}

LM_TEST(frames_range_refused)
{
	char err[256] = "";
	struct lm_scene *sc = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(sc, "%s", err);
	sc->anim = still_anim(4);
	struct lm_render_params p = { .frame_start = 2, .frame_end = 7, .frame_end_set = 1 };
	int a, b;
	LM_CHECK(lm_frames_range(sc, &p, &a, &b, err, sizeof(err)) == -EINVAL &&
			 strstr(err, "2..7") && strstr(err, "4 frames"),
		 "frames 2..7 of 4: %s", err);
	p.frame_end = -1;
	LM_CHECK(lm_frames_range(sc, &p, &a, &b, err, sizeof(err)) == 0 && a == 2 && b == 3,
		 "2..last: %d..%d %s", a, b, err);
	p.frame_end = 0;
	LM_CHECK(lm_frames_range(sc, &p, &a, &b, err, sizeof(err)) == -EINVAL, "2..0 accepted");
	p.frame_start = 0;
	LM_CHECK(lm_frames_range(sc, &p, &a, &b, err, sizeof(err)) == 0 && a == 0 && b == 0,
		 "0..0: %d..%d", a, b);
	p.frame_end_set = 0; /* an unset 0: the last frame */
	LM_CHECK(lm_frames_range(sc, &p, &a, &b, err, sizeof(err)) == 0 && b == 3, "unset end: %d", b);
	lm_scene_free(sc);
}

/* The moving world: a ground plane and a back wall under a sun (rising
 * along sun_path a degree a frame, two in azimuth, when sun_moves), and a
 * floating square (the occluder) sliding 10 cm a frame along x; seen from
 * above and in front. */
static struct lm_scene *moving_scene(int frames, int sun_moves, char *err, size_t errlen)
{
	struct lm_scene *s = lm_fix_scene_new("moving");
	float grey[3] = { 0.6f, 0.6f, 0.6f }, red[3] = { 0.7f, 0.3f, 0.2f };
	if (!s || lm_fix_material(s, grey, 0, 1, NULL) < 0 || lm_fix_material(s, red, 0, 1, NULL) < 0)
		return NULL;
	float c0[3] = { 0, 0, 0 }, u0[3] = { 3, 0, 0 }, v0[3] = { 0, 0, -3 };
	float c1[3] = { 0, 1.5f, -3 }, u1[3] = { 3, 0, 0 }, v1[3] = { 0, 1.5f, 0 };
	float c2[3] = { 0, 1.0f, 0 }, u2[3] = { 0.6f, 0, 0 }, v2[3] = { 0, 0, -0.6f };
	if (lm_fix_quad(s, c0, u0, v0, 0) || lm_fix_quad(s, c1, u1, v1, 0))
		return NULL;
	size_t vfirst = s->nverts;
	if (lm_fix_quad(s, c2, u2, v2, 1))
		return NULL;
	float eye[3] = { 0, 4, 5 }, fwd[3] = { 0, -0.6f, -0.8f }, up[3] = { 0, 0.8f, -0.6f };
	lm_fix_camera(s, eye, fwd, up, 0.9f);
	s->sky.has_sun = 1;
	s->sky.has_sky = 1;
	for (int k = 0; k < 3; k++) {
		s->sky.sun_irradiance[k] = 3.0f;
		s->sky.sky_radiance[k] = 0.1f;
	}
	s->sky.sun_direction[1] = 1;
	if (!(s = lm_fix_finish(s, err, errlen)))
		return NULL;
	struct lm_anim *a = calloc(1, sizeof(*a));
	s->anim = a;
	if (!a)
		return s;
	a->frames = frames;
	a->fps = 24;
	a->nnodes = 1;
	a->nodes = calloc(1, sizeof(*a->nodes));
	a->nchannels = 1;
	a->channels = calloc(1, sizeof(*a->channels));
	a->nmeshes = 1;
	a->meshes = calloc(1, sizeof(*a->meshes));
	a->sun_path = malloc((size_t)frames * 3 * sizeof(float));
	float *times = malloc(2 * sizeof(float)), *vals = calloc(6, sizeof(float));
	if (!a->nodes || !a->channels || !a->meshes || !a->sun_path || !times || !vals)
		return s;
	a->nodes[0] = (struct lm_anim_node){ .parent = -1, .r = { 0, 0, 0, 1 }, .s = { 1, 1, 1 },
					     .light = -1 };
	times[0] = 0;
	times[1] = (float)(frames - 1) / 24;
	vals[0] = -0.05f * (frames - 1); /* 10 cm a frame */
	vals[3] = 0.05f * (frames - 1);

	a->channels[0] = (struct lm_anim_channel){ 0, LM_ANIM_TRANSLATION,
						   { LM_ANIM_LINEAR, 2, 3, times, vals } };
	struct lm_anim_mesh *m = &a->meshes[0];
	m->node = 0;
	m->vfirst = vfirst;
	m->vcount = 4;
	m->pos = malloc(12 * sizeof(float));
	m->nrm = malloc(12 * sizeof(float));
	if (m->pos && m->nrm) {
		memcpy(m->pos, s->positions + 3 * vfirst, 12 * sizeof(float));
		memcpy(m->nrm, s->normals + 3 * vfirst, 12 * sizeof(float));
	}
	for (int f = 0; f < frames; f++) {
		/* a degree a frame in elevation, two in azimuth (anim's pace) */
		float el = (float)((30.0 + f) * M_PI / 180), az = (float)((20.0 + 2 * f) * M_PI / 180);
		if (!sun_moves)
			el = (float)(30 * M_PI / 180), az = (float)(20 * M_PI / 180);
		a->sun_path[3 * f] = cosf(el) * cosf(az);
		a->sun_path[3 * f + 1] = sinf(el);
		a->sun_path[3 * f + 2] = cosf(el) * sinf(az);
	}
	return s;
}

/* Column j is one light path in every frame: with the occluder moving,
 * every frame's set has the union's size, and the direct sun sample keeps
 * its index while its direction follows sun_path. */
LM_TEST(frames_vpls_aligned)
{
	char err[256] = "";
	struct lm_scene *sc = moving_scene(4, 1, err, sizeof(err));
	LM_CHECK(sc && sc->anim && sc->anim->meshes[0].pos, "scene: %s", err);
	struct lm_anim_frame fr = { 0 };
	LM_CHECK(lm_anim_pose(sc->anim, sc, lm_anim_frame_time(sc->anim, 3), &fr, err, sizeof(err)) == 0,
		 "pose: %s", err);
	LM_CHECK(fabsf(fr.scene.positions[3 * sc->anim->meshes[0].vfirst] -
		       (sc->positions[3 * sc->anim->meshes[0].vfirst] + 0.15f)) < 1e-5f,
		 "the occluder at frame 3 is not at +0.15");
	struct lm_bvh *b0 = lm_bvh_create(sc, err, sizeof(err)), *b3 = lm_bvh_create(&fr.scene, err, sizeof(err));
	LM_CHECK(b0 && b3, "bvh: %s", err);
	struct lm_vpl_params vp = { .count = 500, .seed = 3 };
	struct lm_vpl_set *v0 = lm_vpl_trace(sc, b0, &vp, err, sizeof(err));
	struct lm_vpl_set *v3 = lm_vpl_trace(&fr.scene, b3, &vp, err, sizeof(err));
	LM_CHECK(v0 && v3 && v0->ids && v3->ids, "trace: %s", err);
	/* the same particle's first hit, where it hit the ground in both frames:
	 * the same point (the path starts from the same sample) */
	size_t same = 0, shared = 0;
	for (size_t i = v0->ndirect, k = v3->ndirect; i < v0->count && k < v3->count;) {
		if (v0->ids[i] < v3->ids[k]) {
			i++;
		} else if (v0->ids[i] > v3->ids[k]) {
			k++;
		} else {
			shared++;
			same += memcmp(v0->vpls[i].pos, v3->vpls[k].pos, sizeof(float) * 3) == 0;
			i++, k++;
		}
	}
	LM_NOTE("500 VPLs, frames 0 and 3: %zu path ids shared, %zu at the same point", shared, same);
	LM_CHECK(shared > v0->count / 3 && same > 0 && same < shared, "shared %zu, same %zu", shared,
		 same);
	lm_vpl_set_free(v0);
	lm_vpl_set_free(v3);
	lm_bvh_destroy(b0);
	lm_bvh_destroy(b3);
	lm_anim_frame_release(&fr);

	/* through lm_render_frames: every frame one size, the reference */
	struct seq ref;
	struct lm_render_stats st;
	LM_CHECK(render_seq(sc, LM_METHOD_REFERENCE, 24, 18, 500, 0, 0, 1, &ref, &st, err,
			    sizeof(err)) == 0, "reference: %s", err);
	LM_CHECK(ref.n == 4 && st.nvpls >= 500, "frames %d, VPLs %zu", ref.n, st.nvpls);
	LM_CHECK(lm_image_rel_rms(ref.img[0], ref.img[3]) > 0.01, "frames 0 and 3 are alike");
	seq_free(&ref);
	lm_scene_free(sc);
}

/* A still animation of 8 frames: the mean of the tensor over seeds
 * converges to every frame's reference (as render_mrcs_unbiased), and its
 * error is no worse than per-frame MRCS with as many shadow maps. */
LM_TEST(tensor_still_unbiased_and_no_worse_than_mrcs)
{
	char err[256] = "";
	struct lm_scene *sc = lm_scene_open("cornell", NULL, err, sizeof(err));
	LM_CHECK(sc, "%s", err);
	sc->anim = still_anim(8);
	const int W = 48, H = 48, N = 12, F = 8, K = 40;
	const size_t V = 400;
	struct seq ref, s;
	struct lm_render_stats st;
	LM_CHECK(render_seq(sc, LM_METHOD_REFERENCE, W, H, V, 0, 0, 1, &ref, &st, err, sizeof(err)) == 0,
		 "reference: %s", err);
	LM_CHECK(ref.n == F, "%d reference frames", ref.n);
	struct lm_image *mean[8];
	for (int f = 0; f < F; f++)
		mean[f] = lm_image_create(W, H);
	double single = 0, mrcs = 0;
	size_t maps = 0;
	for (int k = 0; k < N; k++) {
		LM_CHECK(render_seq(sc, LM_METHOD_TENSOR, W, H, V, 30, K, 100 + k, &s, &st, err,
				    sizeof(err)) == 0 && s.n == F, "tensor seed %d: %s", k, err);
		maps += st.columns;
		single += mean_error(&s, &ref) / N;
		for (int f = 0; f < F; f++)
			for (size_t i = 0; i < (size_t)W * H * 3; i++)
				mean[f]->rgb[i] += s.img[f]->rgb[i] / N;
		seq_free(&s);
	}
	size_t per_frame = (maps / N + F - 1) / F;
	for (int k = 0; k < N / 2; k++) {
		LM_CHECK(render_seq(sc, LM_METHOD_MRCS, W, H, V, 30, (int)per_frame, 100 + k, &s, &st,
				    err, sizeof(err)) == 0, "mrcs seed %d: %s", k, err);
		mrcs += mean_error(&s, &ref) / (N / 2);
		seq_free(&s);
	}
	double worst = 0;
	for (int f = 0; f < F; f++)
		worst = fmax(worst, lm_image_rel_rms(mean[f], ref.img[f]));
	LM_NOTE("cornell %zu VPLs %dx%d, 8 still frames: tensor %d clusters, %.1f shadow maps per frame, "
		"error %.4f; mean of %d seeds %.4f in the worst frame (1/sqrt(N) = %.2f); per-frame "
		"mrcs at %zu columns %.4f", V, W, H, K, (double)maps / N / F, single, N, worst,
		1 / sqrt((double)N), per_frame, mrcs);
	LM_CHECK(worst < 0.4 * single, "the mean of %d tensor renders %.4f is not converging (single %.4f)",
		 N, worst, single);
	LM_CHECK(single <= 1.05 * mrcs, "tensor %.4f is worse than per-frame mrcs %.4f", single, mrcs);
	for (int f = 0; f < F; f++)
		lm_image_free(mean[f]);
	seq_free(&ref);
	lm_scene_free(sc);
}

/* With motion (the occluder slides under a still sun): each frame's error
 * against its own reference stays bounded, and the tensor flickers less
 * than per-frame MRCS given as many shadow maps.  (A moving sun:
 * tensor_moving_sun_steadier, and bench/TUNING.md, "Animations".) */
LM_TEST(tensor_motion_bounded_and_steadier)
{
	char err[256] = "";
	const int F = 8, W = 48, H = 36, S = 4;
	const size_t V = 600;
	struct lm_scene *sc = moving_scene(F, 0, err, sizeof(err));
	LM_CHECK(sc && sc->anim && sc->anim->meshes[0].pos, "scene: %s", err);
	struct seq ref, s;
	struct lm_render_stats st;
	LM_CHECK(render_seq(sc, LM_METHOD_REFERENCE, W, H, V, 0, 0, 1, &ref, &st, err, sizeof(err)) == 0,
		 "reference: %s", err);
	double et = 0, em = 0, ft = 0, fm = 0, worst = 0;
	size_t maps = 0;
	for (int k = 0; k < S; k++) {
		LM_CHECK(render_seq(sc, LM_METHOD_TENSOR, W, H, V, 40, 60, 50 + k, &s, &st, err,
				    sizeof(err)) == 0 && s.n == F, "tensor: %s", err);
		maps += st.columns;
		for (int f = 0; f < F; f++)
			worst = fmax(worst, lm_image_rel_rms(s.img[f], ref.img[f]));
		et += mean_error(&s, &ref) / S;
		ft += lm_frames_flicker((const struct lm_image *const *)s.img,
					(const struct lm_image *const *)ref.img, F) / S;
		seq_free(&s);
	}
	int per_frame = (int)((maps / S + F - 1) / F);
	for (int k = 0; k < S; k++) {
		LM_CHECK(render_seq(sc, LM_METHOD_MRCS, W, H, V, 40, per_frame, 50 + k, &s, &st, err,
				    sizeof(err)) == 0, "mrcs: %s", err);
		em += mean_error(&s, &ref) / S;
		fm += lm_frames_flicker((const struct lm_image *const *)s.img,
					(const struct lm_image *const *)ref.img, F) / S;
		seq_free(&s);
	}
	LM_NOTE("moving: tensor 60 clusters (%.1f shadow maps a frame): error %.4f (worst frame %.4f), "
		"flicker %.4f; per-frame mrcs %d columns: error %.4f, flicker %.4f (%.2fx)",
		(double)maps / S / F, et, worst, ft, per_frame, em, fm, fm / ft);
	LM_CHECK(worst < 0.1 && worst < 3 * em, "a tensor frame's error %.4f (mrcs mean %.4f)", worst,
		 em);
	LM_CHECK(ft < 0.5 * fm, "tensor flicker %.4f not under half of per-frame mrcs's %.4f", ft, fm);
	seq_free(&ref);
	lm_scene_free(sc);
}

/* First hits of the same particle in two sets, where both have one with
 * power: the median distance between them, and how many pairs. */
static double first_hit_drift(const struct lm_vpl_set *a, const struct lm_vpl_set *b, size_t *pairs)
{
	double *d = malloc((a->count + 1) * sizeof(*d));
	size_t n = 0;
	for (size_t i = a->ndirect, k = b->ndirect; d && i < a->count && k < b->count;) {
		if (a->ids[i] < b->ids[k]) {
			i++;
		} else if (a->ids[i] > b->ids[k]) {
			k++;
		} else {
			if ((a->ids[i] & 2047) == 0) {
				float v[3];
				for (int q = 0; q < 3; q++)
					v[q] = a->vpls[i].pos[q] - b->vpls[k].pos[q];
				d[n++] = sqrt(lm_dot(v, v));
			}
			i++, k++;
		}
	}
	*pairs = n;
	double m = -1;
	if (n) { /* a median by selection sort of the lower half */
		for (size_t i = 0; i <= n / 2; i++)
			for (size_t k = i + 1; k < n; k++)
				if (d[k] < d[i]) {
					double t = d[i];
					d[i] = d[k];
					d[k] = t;
				}
		m = d[n / 2];
	}
	free(d);
	return m;
}

static double indirect_power(const struct lm_vpl_set *v)
{
	double p = 0;
	for (size_t i = v->ndirect; i < v->count; i++)
		p += v->vpls[i].power[0] + v->vpls[i].power[1] + v->vpls[i].power[2];
	return p;
}

/* The sun's particles over an animation (vpl.h, lm_vpl_anchor): started
 * on a disk fixed for the whole animation, the same particle's first hit
 * in two consecutive frames of a moving sun stays where it was (the
 * ground does not move), while the disk facing the sun moves it with the
 * sun; and the anchored set carries the same light (its indirect power
 * agrees with the facing disk's over seeds). */
LM_TEST(frames_sun_particles_stay_put)
{
	char err[256] = "";
	struct lm_scene *sc = moving_scene(4, 1, err, sizeof(err));
	LM_CHECK(sc && sc->anim && sc->anim->sun_path, "scene: %s", err);
	struct lm_anim_frame fr[2];
	memset(fr, 0, sizeof(fr));
	struct lm_bvh *b[2];
	float cmin = 1, tmax = 0;
	for (int i = 0; i < 2; i++) {
		LM_CHECK(lm_anim_pose(sc->anim, sc, lm_anim_frame_time(sc->anim, 1 + i), &fr[i], err,
				      sizeof(err)) == 0, "pose: %s", err);
		LM_CHECK((b[i] = lm_bvh_create(&fr[i].scene, err, sizeof(err))) != NULL, "bvh: %s", err);
		float c = fr[i].scene.sky.sun_direction[1];
		cmin = fminf(cmin, c);
		tmax = fmaxf(tmax, sqrtf(1 - c * c) / c);
	}
	LM_CHECK(fabsf(fr[0].scene.sky.sun_direction[0] - fr[1].scene.sky.sun_direction[0]) > 0.01f,
		 "the sun does not move between frames 1 and 2");
	/* frames.c's disk: the floor's plane (y = 0), covering the sphere's
	 * shadow from the sun's lowest direction */
	float R = 0.5f * lm_scene_diagonal(sc), centre[3];
	for (int q = 0; q < 3; q++)
		centre[q] = 0.5f * (sc->bounds_min[q] + sc->bounds_max[q]);
	float h = centre[1] - sc->bounds_min[1];
	struct lm_vpl_dir_anchor dir[1] = { { { 0, 1, 0 }, h, R / cmin + h * tmax, cmin } };
	struct lm_vpl_anchor an = { { centre[0], centre[1], centre[2] }, R, 1, dir };
	LM_CHECK(sc->nlights == 0 && sc->sky.has_sun, "the sun is the sky's (dir[nlights])");
	double moved[2], pw[2][2] = { { 0 } };
	size_t pairs[2];
	for (int k = 0; k < 2; k++) { /* k 0: the disk facing the sun, 1: anchored */
		for (int seed = 1; seed <= 6; seed++) {
			struct lm_vpl_params vp = { .count = 1500, .seed = (uint64_t)seed,
						    .anchor = k ? &an : NULL };
			struct lm_vpl_set *v0 = lm_vpl_trace(&fr[0].scene, b[0], &vp, err, sizeof(err));
			struct lm_vpl_set *v1 = lm_vpl_trace(&fr[1].scene, b[1], &vp, err, sizeof(err));
			LM_CHECK(v0 && v1 && v0->ids && v1->ids, "trace: %s", err);
			if (seed == 1)
				moved[k] = first_hit_drift(v0, v1, &pairs[k]);
			pw[k][0] += indirect_power(v0) / 6;
			pw[k][1] += indirect_power(v1) / 6;
			lm_vpl_set_free(v0);
			lm_vpl_set_free(v1);
		}
	}
	LM_NOTE("sun 1 deg up, 2 deg round a frame: the same particle's first hit moves %.4f m "
		"(median of %zu) with the disk facing the sun, %.4f m (%zu) with the anchored disk; "
		"indirect power %.4f / %.4f (facing), %.4f / %.4f (anchored)", moved[0], pairs[0],
		moved[1], pairs[1], pw[0][0], pw[0][1], pw[1][0], pw[1][1]);
	LM_CHECK(pairs[0] > 200 && pairs[1] > 200, "too few shared first hits: %zu, %zu", pairs[0],
		 pairs[1]);
	LM_CHECK(moved[0] > 0.02 && moved[1] < 0.1 * moved[0],
		 "anchored first hits move %.4f m, facing %.4f m", moved[1], moved[0]);
	for (int i = 0; i < 2; i++)
		LM_CHECK(fabs(pw[1][i] / pw[0][i] - 1) < 0.05, "frame %d: anchored power %.4f, facing %.4f",
			 i + 1, pw[1][i], pw[0][i]);
	for (int i = 0; i < 2; i++) {
		lm_bvh_destroy(b[i]);
		lm_anim_frame_release(&fr[i]);
	}
	lm_scene_free(sc);
}

/* A moving sun (a degree up, two round a frame) over the sliding
 * occluder: with the sun's particles anchored over the animation
 * (frames.c), the tensor flickers less than per-frame MRCS at as many
 * shadow maps, and keeping the frames open between its two visits
 * changes no pixel. */
LM_TEST(tensor_moving_sun_steadier)
{
	char err[256] = "";
	const int F = 8, W = 48, H = 36, S = 3;
	const size_t V = 600;
	struct lm_scene *sc = moving_scene(F, 1, err, sizeof(err));
	LM_CHECK(sc && sc->anim && sc->anim->meshes[0].pos, "scene: %s", err);
	struct seq ref, s, u;
	struct lm_render_stats st;
	LM_CHECK(render_seq(sc, LM_METHOD_REFERENCE, W, H, V, 0, 0, 1, &ref, &st, err, sizeof(err)) == 0,
		 "reference: %s", err);
	double et = 0, em = 0, ft = 0, fm = 0;
	size_t maps = 0;
	for (int k = 0; k < S; k++) {
		LM_CHECK(render_seq(sc, LM_METHOD_TENSOR, W, H, V, 40, 60, 50 + k, &s, &st, err,
				    sizeof(err)) == 0 && s.n == F, "tensor: %s", err);
		maps += st.columns;
		et += mean_error(&s, &ref) / S;
		ft += lm_frames_flicker((const struct lm_image *const *)s.img,
					(const struct lm_image *const *)ref.img, F) / S;
		for (int f = 0; f < F; f++)
			LM_CHECK(s.t_total[f] > 0 && s.t_total[f] <= st.t_total,
				 "frame %d's t_total %.4f (sequence %.4f)", f, s.t_total[f], st.t_total);
		if (k == 0) { /* the same without the frames kept open */
			struct lm_render_params p = { .method = LM_METHOD_TENSOR, .width = W, .height = H,
						      .spp = 1, .vpls = V, .seed = 50, .vpl_seed = 7,
						      .rows = 40, .columns = 60,
						      .visibility = LM_VIS_RAYTRACE, .preview_columns = -1,
						      .frame_end = -1, .frames_cache_mb = -1 };
			memset(&u, 0, sizeof(u));
			LM_CHECK(lm_render_frames(sc, &p, keep_frame, NULL, &u, NULL, err, sizeof(err)) == 0 &&
				 u.n == F, "tensor, no cache: %s", err);
			for (int f = 0; f < F; f++)
				LM_CHECK(!memcmp(u.img[f]->rgb, s.img[f]->rgb, (size_t)W * H * 3 * sizeof(float)),
					 "frame %d differs without the cache", f);
			seq_free(&u);
		}
		seq_free(&s);
	}
	int per_frame = (int)((maps / S + F - 1) / F);
	for (int k = 0; k < S; k++) {
		LM_CHECK(render_seq(sc, LM_METHOD_MRCS, W, H, V, 40, per_frame, 50 + k, &s, &st, err,
				    sizeof(err)) == 0, "mrcs: %s", err);
		em += mean_error(&s, &ref) / S;
		fm += lm_frames_flicker((const struct lm_image *const *)s.img,
					(const struct lm_image *const *)ref.img, F) / S;
		seq_free(&s);
	}
	LM_NOTE("moving sun: tensor 60 clusters (%.1f shadow maps a frame): error %.4f, flicker %.4f; "
		"per-frame mrcs %d columns: error %.4f, flicker %.4f (%.2fx)", (double)maps / S / F, et,
		ft, per_frame, em, fm, fm / ft);
	LM_CHECK(ft < fm, "tensor flicker %.4f not under per-frame mrcs's %.4f", ft, fm);
	seq_free(&ref);
	lm_scene_free(sc);
}

/* lumatrix render: numbered outputs, one file a frame, of the animated
 * scene; the refusals name the problem and exit 2. */
LM_TEST(frames_cli_numbered_outputs)
{
	char out[8192], args[2048];
	const char *d = lm_test_tmpdir();
	snprintf(args, sizeof(args),
		 "render anim --method tensor --width 24 --height 18 --vpls 300 --rows 10 "
		 "--columns 20 --frames 3:5 --visibility raytrace -q -o %s/f_%%03d.png -o %s/f_%%03d.exr "
		 "--stats %s/s.json", d, d, d);
	int rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 0, "tensor frames 3..5 exited %d: %s", rc, out);
	for (int f = 2; f <= 6; f++) {
		char p[1024];
		snprintf(p, sizeof(p), "%s/f_%03d.png", d, f);
		FILE *fp = fopen(p, "rb");
		LM_CHECK((fp != NULL) == (f >= 3 && f <= 5), "frame %d's file %s", f,
			 fp ? "written" : "missing");
		if (fp)
			fclose(fp);
	}
	snprintf(args, sizeof(args), "render anim --frames 0:3 -q -o %s/one.png", d);
	rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 2 && strstr(out, "need a numbered name"), "unnumbered: %d %s", rc, out);
	snprintf(args, sizeof(args), "render anim -q -o %s/x_%%s.png", d);
	rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 2 && strstr(out, "frame number is one %d"), "%%s: %d %s", rc, out);
	snprintf(args, sizeof(args), "render anim --frames 38:45 -q -o %s/x_%%d.png", d);
	rc = lm_test_run_cli(args, out, sizeof(out));
	LM_CHECK(rc == 2 && strstr(out, "40 frames"), "38:45: %d %s", rc, out);
}

/* What lm_render_frames reported: each progress call's stage and frame,
 * the frames handed over, and the calls after one that asked to stop. */
#define MAXR 4096
struct reports {
	int n, frames_out, cancel_at, cancel_n, cancelled, late;
	char stage[MAXR][16];
	int frame[MAXR];
	double fraction[MAXR];
};

static int rec_progress(void *ud, const struct lm_progress *p)
{
	struct reports *r = ud;
	r->late += r->cancelled;
	if (r->n < MAXR) {
		snprintf(r->stage[r->n], sizeof(r->stage[0]), "%s", p->stage);
		r->frame[r->n] = p->frame;
		r->fraction[r->n] = p->fraction;
	}
	r->n++;
	if ((r->cancel_at >= 0 && !strcmp(p->stage, "vpls") && p->frame >= r->cancel_at) ||
	    r->n == r->cancel_n)
		r->cancelled = 1;
	return r->cancelled;
}

static int rec_frame(void *ud, const struct lm_frame_out *f)
{
	struct reports *r = ud;
	(void)f;
	r->late += r->cancelled;
	r->frames_out++;
	return 0;
}

static int progress_run(enum lm_method m, int cancel_at, int cancel_n, struct reports *r,
			char *err, size_t errlen)
{
	char e2[256] = "";
	struct lm_scene *sc = lm_scene_open("anim", NULL, e2, sizeof(e2));
	if (!sc) {
		snprintf(err, errlen, "anim: %s", e2);
		return -EINVAL;
	}
	struct lm_render_params p = { .method = m, .width = 16, .height = 12, .spp = 1, .vpls = 60,
				      .seed = 1, .rows = 8, .columns = 16,
				      .visibility = LM_VIS_RAYTRACE, .preview_columns = -1,
				      .frame_start = 2, .frame_end = 5, .frame_end_set = 1 };
	memset(r, 0, sizeof(*r));
	r->cancel_at = cancel_at;
	r->cancel_n = cancel_n;
	int rc = lm_render_frames(sc, &p, rec_frame, rec_progress, r, NULL, err, errlen);
	lm_scene_free(sc);
	return rc;
}

/* The VPL tracing phase (every frame's, before any render) reports stage
 * "vpls" for each frame, its fraction moving, and a cancel there stops
 * before the next frame is traced. */
LM_TEST(frames_vpls_progress_and_cancel)
{
	static struct reports r;
	char err[256] = "";
	enum lm_method ms[] = { LM_METHOD_MRCS, LM_METHOD_TENSOR };
	for (int k = 0; k < 2; k++) {
		int rc = progress_run(ms[k], -1, -1, &r, err, sizeof(err));
		LM_CHECK(rc == 0 && r.frames_out == 4, "%s: rc %d, %d frames: %s",
			 lm_method_name(ms[k]), rc, r.frames_out, err);
		int first_render = 0;
		while (first_render < r.n && first_render < MAXR && !strcmp(r.stage[first_render], "vpls"))
			first_render++;
		LM_CHECK(first_render < r.n && first_render < MAXR, "%s: no render stage reported",
			 lm_method_name(ms[k]));
		for (int f = 2; f <= 5; f++) {
			int seen = 0;
			for (int i = 0; i < first_render; i++)
				seen += r.frame[i] == f;
			LM_CHECK(seen, "%s: no \"vpls\" report of frame %d before the first render stage "
				       "(\"%s\", report %d of %d)",
				 lm_method_name(ms[k]), f, r.stage[first_render], first_render, r.n);
		}
		for (int i = 1; i <= first_render; i++)
			LM_CHECK(r.fraction[i] > r.fraction[i - 1] && r.fraction[i] <= 1,
				 "%s: fraction %g after %g (report %d)", lm_method_name(ms[k]),
				 r.fraction[i], r.fraction[i - 1], i);
	}

	/* cancel on the first "vpls" report of frame 3 (the range's second) */
	int rc = progress_run(LM_METHOD_MRCS, 3, -1, &r, err, sizeof(err));
	LM_NOTE("cancel at frame 3's vpls: rc %d, %d reports, %d frames out", rc, r.n, r.frames_out);
	LM_CHECK(rc == -ECANCELED, "cancelled run returned %d: %s", rc, err);
	LM_CHECK(r.cancelled && r.late == 0 && r.frames_out == 0,
		 "after the cancel: %d calls, %d frames delivered", r.late, r.frames_out);
	for (int i = 0; i < r.n && i < MAXR; i++)
		LM_CHECK(!strcmp(r.stage[i], "vpls") && r.frame[i] <= 3,
			 "report %d: stage %s frame %d before the cancel took", i, r.stage[i], r.frame[i]);

	/* cancel on the second report: still frame 2's, while the particles'
	 * start frame is posed over the animation's 40 frames */
	rc = progress_run(LM_METHOD_MRCS, -1, 2, &r, err, sizeof(err));
	LM_CHECK(rc == -ECANCELED && r.n == 2 && r.late == 0 && r.frames_out == 0,
		 "cancel at the second report: rc %d, %d reports, %d late, %d frames: %s", rc, r.n,
		 r.late, r.frames_out, err);
	LM_CHECK(r.frame[1] == 2, "the second report is frame %d's (stage %s), not the first frame's",
		 r.frame[1], r.stage[1]);
}
