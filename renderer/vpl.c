/* vpl.c -- virtual point lights by particle tracing; see vpl.h.
 *
 * DESIGN
 *   Emitters.  Every light becomes an emitter with a scalar power (mean over
 *   RGB, in W) used to choose particle origins: point 4 pi I, spot
 *   2 pi (1 - cos_outer) I (the cone it is sampled in), directional/sun
 *   E pi R^2 and sky L 2 pi pi R^2 through a disk of the bounding sphere's
 *   radius R, and all emissive triangles together as one emitter of power
 *   sum pi L A (front faces only), with a CDF over its triangles.
 *   (The emitters and their sampling: vpl_emit.c.)
 *
 *   Direct budget.  Point/spot lights give one OMNI VPL each, the sun and
 *   each directional light one DIRECTIONAL VPL.  The area lights and the
 *   sky share Kd = round(count * direct_fraction) samples (never more than
 *   count minus the punctual VPLs), split in proportion to their powers
 *   (each gets at least one when both exist and Kd >= 2).  Area samples are
 *   stratified along the triangle CDF (one jittered stratum per sample,
 *   the stratum's fraction and a rotated van der Corput number placing the
 *   point in its triangle); every sample carries the same scalar power
 *   P_area / K_area, so the direct set conserves the area power exactly.
 *   Sky samples are uniform in solid angle over the +Y hemisphere
 *   (stratified in cos theta, van der Corput in phi), irradiance
 *   L * 2 pi / K_sky each.
 *
 *   Indirect VPLs.  Particle i draws everything from its own stream
 *   lm_rng_seed(seed, i): emitter, origin, direction.  Every surface hit
 *   deposits an ORIENTED VPL with the particle's flux (black surfaces end
 *   the path without one), then the path continues with probability
 *   q = min(0.95, max_c(kd + ks)) in a cosine-weighted direction, flux *=
 *   f * pi / q, for at most max_bounces hits.  Particles run in batches on
 *   lm_parallel_for threads, each writing its own slots, and are assembled
 *   in particle order until count - ndirect VPLs exist (the last path may
 *   be cut short) or 50 * count particles have been launched; finally every
 *   indirect power is divided by the number launched.  So the result
 *   depends only on the scene, the parameters and the seed, not on the
 *   thread count or the batch sizes.
 *
 *   Animations (vpl.h, lm_vpl_anchor).  The sun and the sky start from
 *   the animation's sphere, and an anchored directional light from its
 *   disk fixed over the frames, so particle i draws the same emitter and
 *   the same disk point in every frame and its hits move only as the
 *   light's direction through that point does (none on the disk's plane).
 *   Without an anchor, the disk faces the light (a still frame).
 *
 *   emitted_power (vpl.h): sum over lights of mean-RGB pi L A (area, W),
 *   I (point/spot, W/sr), E (sun/directional, W/m^2) and pi L (sky: the
 *   irradiance it gives a horizontal surface, W/m^2).
 */
#include "vpl.h"
#include "vpl_local.h"
#include "bvh.h"
#include "gbuffer.h"
#include "lighttree.h"
#include "params.h"
#include "scene.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Traces particle index i; writes at most max_bounces VPLs to out and
 * returns how many. */
static int trace_particle(const struct vpl_ctx *c, uint64_t i, struct lm_vpl *out)
{
	const struct lm_scene *s = c->s;
	lm_rng r;
	float o[3], d[3], flux[3];
	int n = 0;
	lm_rng_seed(&r, c->seed, i);
	if (!lmi_vpl_particle_start(c, &r, o, d, flux))
		return 0;
	for (int bounce = 0; bounce < c->max_bounces; bounce++) {
		struct lm_hit h;
		if (!lm_bvh_intersect(c->b, o, d, 0.0f, INFINITY, &h))
			break;
		float wi[3] = { -d[0], -d[1], -d[2] };
		float p[3], ng[3], ns[3], kd[3], ks[3], e;
		lm_surface_frame(s, &h, wi, p, ng, ns);
		lm_surface_material(s, h.tri, h.b1, h.b2, kd, ks, &e);
		float refl[3] = { kd[0] + ks[0], kd[1] + ks[1], kd[2] + ks[2] };
		float qmax = max3(refl);
		if (!(qmax > 0.0f))
			break;
		struct lm_vpl *v = &out[n++];
		memset(v, 0, sizeof(*v));
		v->type = LM_VPL_ORIENTED;
		v->alpha = e;
		lm_surface_lift(c->b, p, ng, c->eps, v->pos);
		for (int k = 0; k < 3; k++) {
			v->nrm[k] = ns[k];
			v->wi[k] = wi[k];
			v->power[k] = flux[k];
			v->kd[k] = kd[k];
			v->ks[k] = ks[k];
		}
		float q = fminf(0.95f, qmax);
		if (lm_rng_float(&r) >= q)
			break;
		float nd[3], f[3];
		lm_around(ns, sqrtf(lm_rng_float(&r)), 2.0f * (float)VPL_PI * lm_rng_float(&r), nd);
		if (!(lm_dot(nd, ng) > 0.0f))
			break;
		lm_brdf(ns, wi, nd, kd, ks, e, f);
		for (int k = 0; k < 3; k++) {
			flux[k] *= f[k] * (float)VPL_PI / q;
			o[k] = v->pos[k];
			d[k] = nd[k];
		}
		if (!(max3(flux) > 0.0f))
			break;
	}
	return n;
}

static void trace_batch(void *ctx, size_t begin, size_t end)
{
	struct vpl_ctx *c = ctx;
	for (size_t i = begin; i < end; i++)
		c->nslots[i] = trace_particle(c, c->first + i, c->slots + i * c->max_bounces);
}

/* Fills out[0 .. want) with indirect VPLs; returns how many, and the
 * particles launched in *launched.  -ENOMEM on failure. */
static long trace_indirect(struct vpl_ctx *c, size_t want, size_t cap, struct lm_vpl *out,
			   uint64_t *ids, uint64_t *launched)
{
	size_t have = 0;
	uint64_t n = 0;
	size_t maxbatch = (size_t)262144 / (size_t)c->max_bounces;
	if (maxbatch < 256)
		maxbatch = 256;
	if (maxbatch > 65536)
		maxbatch = 65536;
	c->slots = malloc(maxbatch * c->max_bounces * sizeof(struct lm_vpl));
	c->nslots = malloc(maxbatch * sizeof(int));
	if (!c->slots || !c->nslots)
		return -ENOMEM;
	while (have < want && n < cap) {
		double yield = n ? (double)have / n : 1.0;
		if (yield < 0.02)
			yield = 0.02;
		double est = (want - have) / yield * 1.05 + 64;
		size_t batch = est > (double)maxbatch ? maxbatch : (size_t)est;
		if (batch < 256)
			batch = 256;
		if (batch > cap - n)
			batch = cap - n;
		if (c->poll && c->poll(c->poll_ud, (double)have / want))
			return -ECANCELED;
		c->first = n;
		lm_parallel_for(batch, 0, trace_batch, c);
		size_t i;
		for (i = 0; i < batch && have < want; i++) {
			size_t take = (size_t)c->nslots[i];
			if (take > want - have)
				take = want - have;
			memcpy(out + have, c->slots + i * c->max_bounces, take * sizeof(*out));
			for (size_t k = 0; k < take; k++)
				ids[have + k] = LM_VPL_PATH_ID(n + i, k);
			have += take;
		}
		n += i;
	}
	*launched = n;
	return (long)have;
}

/* The trace's parameters, defaults filled in, and the light it traces
 * from (*sky: the parameters', the scene's, or the default light in dflt).
 * Sets err and returns -EINVAL on no scene, no light where one is required,
 * or a value out of range. */
static int trace_params(const struct lm_scene *s, const struct lm_bvh *b,
			const struct lm_vpl_params *p, struct vpl_ctx *c, size_t *count,
			double *df, const struct lm_sky **sky, struct lm_sky *dflt, char *err,
			size_t errlen)
{
	if (!s || !b) {
		lm_seterr(err, errlen, "vpl: no scene or BVH");
		return -EINVAL;
	}
	*count = p->count ? p->count : (size_t)lm_param_default("vpls");
	*df = p->direct_fraction > 0.0f ? p->direct_fraction : 0.25;
	c->max_bounces = p->max_bounces ? p->max_bounces : 8;
	c->seed = p->seed;
	c->anchor = p->anchor;
	c->poll = p->poll;
	c->poll_ud = p->poll_ud;
	*sky = p->sky ? p->sky : &s->sky;
	int mode = p->no_default_light ? LM_DEFAULT_LIGHT_OFF
		   : p->default_light_on ? LM_DEFAULT_LIGHT_ON
					 : LM_DEFAULT_LIGHT_AUTO;
	if (lm_scene_default_light(s, *sky, mode, NULL)) {
		lm_scene_default_sky(s, dflt);
		*sky = dflt;
	} else if (!lm_scene_has_light(s, *sky)) {
		lm_seterr(err, errlen, "%s", LM_NO_LIGHT_MESSAGE);
		return -EINVAL;
	}
	if (*count > VPL_MAX_COUNT || !(p->direct_fraction >= 0.0f && p->direct_fraction <= 1.0f) ||
	    c->max_bounces < 0 || c->max_bounces > 1024) {
		lm_seterr(err, errlen,
			  "vpl: bad parameters (count %zu, at most %zu; direct_fraction %g in [0, 1]; "
			  "max_bounces %d in 0..1024)",
			  *count, VPL_MAX_COUNT, (double)p->direct_fraction, c->max_bounces);
		return -EINVAL;
	}
	return 0;
}

/* The scene's bounding sphere and ray offset, for the emitters. */
static void trace_frame(struct vpl_ctx *c)
{
	const struct lm_scene *s = c->s;
	for (int k = 0; k < 3; k++)
		c->centre[k] = 0.5f * (s->bounds_min[k] + s->bounds_max[k]);
	c->radius = 0.5f * lm_scene_diagonal(s);
	if (!(c->radius > 0.0f))
		c->radius = 1.0f;
	c->eps = lm_surface_epsilon(s);
	if (c->anchor && c->anchor->radius > 0.0f) {
		memcpy(c->centre, c->anchor->centre, sizeof(c->centre));
		c->radius = c->anchor->radius;
	}
}

/* How count VPLs divide: one per punctual light (point, spot,
 * directional), a fraction df of the rest direct from area lights and the
 * sky in proportion to their power (each at least one where both shine and
 * there are two to give), the rest indirect. */
struct trace_budget {
	size_t npunct, karea, ksky, ndirect, nind;
	const struct emitter *esky;
};

static void trace_budget(const struct vpl_ctx *c, size_t count, double df, struct trace_budget *t)
{
	size_t npunct = 0;
	for (size_t i = 0; i < c->nem; i++)
		npunct += c->em[i].kind == EM_POINT || c->em[i].kind == EM_SPOT ||
			  c->em[i].kind == EM_DIR;
	const struct emitter *esky = lmi_vpl_find_kind(c, EM_SKY);
	double pa = lmi_vpl_area_power(c), ps = esky ? esky->power : 0.0;
	size_t kd = (size_t)llround(count * df);
	if (kd > (count > npunct ? count - npunct : 0))
		kd = count > npunct ? count - npunct : 0;
	if (pa <= 0.0 && ps <= 0.0)
		kd = 0;
	size_t karea = 0, ksky = 0;
	if (pa > 0.0 && ps > 0.0) {
		karea = (size_t)llround(kd * pa / (pa + ps));
		if (kd >= 2 && karea < 1)
			karea = 1;
		if (kd >= 2 && karea > kd - 1)
			karea = kd - 1;
		ksky = kd - karea;
	} else if (pa > 0.0) {
		karea = kd;
	} else {
		ksky = kd;
	}
	size_t ndirect = npunct + karea + ksky;
	size_t nind = count > ndirect ? count - ndirect : 0;
	if (!c->nem || c->max_bounces == 0)
		nind = 0;
	*t = (struct trace_budget){ npunct, karea, ksky, ndirect, nind, esky };
}

/* The punctual lights' VPLs into v (one each, in emitter order); adds
 * every emitter's power to *emitted.  Returns the count written. */
static size_t trace_punctual(const struct vpl_ctx *c, struct lm_vpl *v, double *emitted)
{
	size_t n = 0;
	for (size_t i = 0; i < c->nem; i++) {
		const struct emitter *e = &c->em[i];
		if (e->kind == EM_SKY) {
			*emitted += VPL_PI * mean3(e->rgb);
			continue;
		}
		if (e->kind == EM_AREA) {
			*emitted += e->power;
			continue;
		}
		*emitted += mean3(e->rgb);
		memset(&v[n], 0, sizeof(v[n]));
		memcpy(v[n].power, e->rgb, sizeof(v[n].power));
		memcpy(v[n].nrm, e->axis, sizeof(v[n].nrm));
		if (e->kind == EM_DIR) {
			v[n].type = LM_VPL_DIRECTIONAL;
			v[n].pad0 = (float)(VPL_PI * c->radius * c->radius);
		} else {
			v[n].type = LM_VPL_OMNI;
			memcpy(v[n].pos, e->pos, sizeof(v[n].pos));
			v[n].cos_outer = e->cos_outer;
			v[n].cos_inner = e->cos_inner;
		}
		n++;
	}
	return n;
}

/* Up to want indirect VPLs into v (their path ids into ids), their power
 * divided by the particles launched (*launched).  Returns how many, or
 * -ENOMEM. */
static long trace_indirect_scaled(struct vpl_ctx *c, size_t want, size_t count,
				  struct lm_vpl *v, uint64_t *ids, uint64_t *launched)
{
	long got = trace_indirect(c, want, VPL_PARTICLE_CAP * count, v, ids, launched);
	if (got < 0)
		return got;
	double inv = *launched ? 1.0 / (double)*launched : 0.0;
	for (long i = 0; i < got; i++)
		for (int k = 0; k < 3; k++)
			v[i].power[k] = (float)(v[i].power[k] * inv);
	return got;
}

struct lm_vpl_set *lm_vpl_trace(const struct lm_scene *s, const struct lm_bvh *b,
				const struct lm_vpl_params *p, char *err, size_t errlen)
{
	static const struct lm_vpl_params defaults = { 0 };
	struct vpl_ctx c = { .s = s, .b = b };
	struct lm_vpl_set *set = NULL;
	const struct lm_sky *sky;
	struct lm_sky dflt;
	struct trace_budget tb;
	size_t count;
	double df, emitted = 0.0;
	uint64_t launched = 0;
	long got = 0;
	if (trace_params(s, b, p ? p : &defaults, &c, &count, &df, &sky, &dflt, err, errlen))
		return NULL;
	trace_frame(&c);
	if (lmi_vpl_build_emitters(&c, sky) != 0)
		goto oom;
	trace_budget(&c, count, df, &tb);
	set = calloc(1, sizeof(*set));
	if (!set || !(set->vpls = malloc((tb.ndirect + tb.nind + 1) * sizeof(struct lm_vpl))) ||
	    !(set->ids = malloc((tb.ndirect + tb.nind + 1) * sizeof(uint64_t))))
		goto oom;
	for (size_t i = 0; i < tb.ndirect; i++)
		set->ids[i] = i; /* direct samples: their index, the same in every frame */
	struct lm_vpl *v = set->vpls + trace_punctual(&c, set->vpls, &emitted);
	if (tb.karea)
		lmi_vpl_direct_area(&c, tb.karea, v);
	v += tb.karea;
	if (tb.ksky)
		lmi_vpl_direct_sky(&c, tb.esky, tb.ksky, v);
	v += tb.ksky;
	if (tb.nind && (got = trace_indirect_scaled(&c, tb.nind, count, v, set->ids + tb.ndirect,
						    &launched)) == -ECANCELED)
		goto cancelled;
	if (got < 0)
		goto oom;
	set->ndirect = tb.ndirect;
	set->count = tb.ndirect + (size_t)got;
	set->particles = (size_t)launched;
	set->emitted_power = emitted;
	goto out;

cancelled:
	lm_seterr(err, errlen, "vpl: cancelled");
	lm_vpl_set_free(set);
	set = NULL;
	errno = ECANCELED;
	goto out;
oom:
	lm_seterr(err, errlen, "vpl: out of memory");
	lm_vpl_set_free(set);
	set = NULL;
out:
	lmi_vpl_emitters_free(&c);
	free(c.slots);
	free(c.nslots);
	return set;
}

int lm_vpl_shortfall(const struct lm_vpl_set *v, size_t asked, char *buf, size_t len)
{
	if (len)
		buf[0] = 0;
	if (!v || v->count >= asked || !len)
		return 0;
	size_t ind = v->count - v->ndirect;
	char per[48] = "";
	if (ind)
		snprintf(per, sizeof(per), " (1 per %.0f)", (double)v->particles / (double)ind);
	if (v->particles)
		snprintf(buf, len, "%zu VPLs of the %zu asked: the particle limit (%d per VPL asked) "
			 "was reached: %zu particles left %zu bounce VPLs%s; the rest left the "
			 "scene or hit black surfaces", v->count, asked, VPL_PARTICLE_CAP,
			 v->particles, ind, per);
	else
		snprintf(buf, len, "%zu VPLs of the %zu asked: no particles were traced", v->count,
			 asked);
	return 1;
}

void lm_vpl_set_free(struct lm_vpl_set *v)
{
	if (!v)
		return;
	lm_lighttree_free(v->tree);
	free(v->vpls);
	free(v->ids);
	free(v);
}

float lm_vpl_luminous_weight(const struct lm_vpl *v)
{
	float p = mean3(v->power);
	switch ((int)v->type) {
	case LM_VPL_ORIENTED:
		return p * (mean3(v->kd) + mean3(v->ks));
	case LM_VPL_OMNI:
		if (v->cos_outer < -1.0f)
			return 4.0f * (float)VPL_PI * p;
		return 2.0f * (float)VPL_PI * (1.0f - 0.5f * (v->cos_outer + v->cos_inner)) * p;
	default:
		return p * (v->pad0 > 0.0f ? v->pad0 : 1.0f);
	}
}

static int cmp_u64(const void *a, const void *b)
{
	uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
	return x < y ? -1 : x > y;
}

int lm_vpl_spatial_order(const struct lm_vpl_set *v, uint32_t *order)
{
	size_t n = v->count;
	uint64_t *key = malloc((n ? n : 1) * sizeof(*key));
	if (!key)
		return -ENOMEM;
	float lo[3] = { INFINITY, INFINITY, INFINITY }, hi[3] = { -INFINITY, -INFINITY, -INFINITY };
	for (size_t k = 0; k < n; k++)
		if ((int)v->vpls[k].type != LM_VPL_DIRECTIONAL)
			for (int a = 0; a < 3; a++) {
				lo[a] = fminf(lo[a], v->vpls[k].pos[a]);
				hi[a] = fmaxf(hi[a], v->vpls[k].pos[a]);
			}
	float ext[3];
	for (int a = 0; a < 3; a++)
		ext[a] = hi[a] > lo[a] ? hi[a] - lo[a] : 1.0f;
	for (size_t k = 0; k < n; k++) {
		uint64_t code = (int)v->vpls[k].type == LM_VPL_DIRECTIONAL
					? UINT32_MAX
					: lm_morton3(v->vpls[k].pos, lo, ext);
		key[k] = code << 32 | (uint64_t)k;
	}
	qsort(key, n, sizeof(*key), cmp_u64);
	for (size_t k = 0; k < n; k++)
		order[k] = (uint32_t)key[k];
	free(key);
	return 0;
}
