/* test_material_alpha.c -- glTF alpha MASK (and BLEND as a mask at 0.5,
 * issue 34) through camera rays, shadow rays, particle paths and the
 * shadow-map oracle's depth pass.  Every input is a glTF written with
 * tests/material_fixture.c. */
#include "test.h"
#include "material_fixture.h"

#include "bvh.h"
#include "gbuffer.h"
#include "gl.h"
#include "oracle.h"
#include "scene.h"
#include "shade.h"
#include "texture.h"
#include "util.h"
#include "vpl.h"
#include "vpl_local.h"
#include "../scenes/gltf_write.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The checker alpha mask (4x4 cells, half open, MASK cutoff 0.5) on a
 * square at y = 0.5 over an opaque floor at y = 0, the sun straight
 * above.  The open cells' share (1/2) passes for camera rays (straight
 * down, through the holes to the floor), shadow rays (floor points under
 * the square lit), and particle paths (the sun's particles land on the
 * floor).  A BLEND material is a mask at 0.5, the same holes. */
static struct lm_scene *alpha_scene(const char *mode, char *err, size_t errlen)
{
	char a1[256], a2[256];
	struct gb b = { 0 };
	int i1 = gb_quad(&b, 0.0f, 2.0f, a1, sizeof(a1));
	int i2 = gb_quad(&b, 0.5f, 1.0f, a2, sizeof(a2));
	unsigned char px[4 * 4 * 4];
	for (int y = 0; y < 4; y++)
		for (int x = 0; x < 4; x++) {
			unsigned char *p = px + 4 * (y * 4 + x);
			p[0] = p[1] = p[2] = 200;
			p[3] = (x + y) % 2 ? 255 : 40; /* 40/255 is below the cutoff */
		}
	int img = gb_image(&b, 4, 4, px);
	char body[4096];
	snprintf(body, sizeof(body),
		 "\"scenes\":[{\"nodes\":[0,1,2],\"extras\":{\"lumatrix\":{\"sun\":{\"direction\":[0,1,0],"
		 "\"irradiance\":[1,1,1]}}}}],"
		 "\"nodes\":[{\"mesh\":0},{\"mesh\":1}," CAMERA_NODE "],%s,"
		 "\"meshes\":[{\"primitives\":[{\"attributes\":{%s},\"indices\":%d,\"material\":0}]},"
		 "{\"primitives\":[{\"attributes\":{%s},\"indices\":%d,\"material\":1}]}],"
		 "\"samplers\":[{\"magFilter\":9728,\"minFilter\":9728}],"
		 "\"materials\":[{\"pbrMetallicRoughness\":{\"metallicFactor\":0}},"
		 "{\"alphaMode\":\"%s\",\"pbrMetallicRoughness\":{\"metallicFactor\":0,"
		 "\"baseColorTexture\":{\"index\":0}}}],"
		 "\"textures\":[{\"source\":%d,\"sampler\":0}]",
		 CAMERA_DOWN, a1, i1, a2, i2, mode, img);
	return gb_load(&b, body, err, errlen);
}

static void alpha_case(const char *mode)
{
	char err[512] = "";
	struct lm_scene *s = alpha_scene(mode, err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	LM_CHECK(lm_scene_has_alpha(s), "no alpha material");
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	LM_CHECK(bv, "bvh: %s", err);
	/* camera rays straight down over the square's middle (a grid of
	 * 40x40 away from the cell edges): half reach the floor */
	int floor_hits = 0, rays = 0, lit = 0;
	for (int y = 0; y < 40; y++)
		for (int x = 0; x < 40; x++) {
			float o[3] = { -0.975f + 0.05f * x, 3, -0.975f + 0.05f * y };
			float d[3] = { 0, -1, 0 };
			struct lm_hit h;
			rays++;
			if (lm_bvh_intersect(bv, o, d, 0, INFINITY, &h) && o[1] - h.t < 0.25f)
				floor_hits++;
			/* the shadow ray of the floor point under it */
			float f[3] = { o[0], 1e-3f, o[2] }, up[3] = { 0, 1, 0 };
			lit += !lm_bvh_occluded(bv, f, up, 0, INFINITY);
		}
	/* particles from the sun, one bounce: where they land under the square */
	struct lm_vpl_params vp = { .count = 40000, .seed = 5, .max_bounces = 1 };
	struct lm_vpl_set *v = lm_vpl_trace(s, bv, &vp, err, sizeof(err));
	LM_CHECK(v, "vpls: %s", err);
	size_t under = 0, on_floor = 0;
	for (size_t k = v->ndirect; k < v->count; k++) {
		const struct lm_vpl *x = &v->vpls[k];
		if (fabsf(x->pos[0]) >= 1 || fabsf(x->pos[2]) >= 1)
			continue;
		under++;
		on_floor += x->pos[1] < 0.25f;
	}
	double fr = (double)on_floor / (double)under;
	double se = sqrt(0.25 / (double)under);
	LM_NOTE("alpha %s: camera rays %d of %d reach the floor, %d of %d floor points lit, "
		"%zu of %zu particles under the square land on the floor (%.4f +- %.4f)", mode,
		floor_hits, rays, lit, rays, on_floor, under, fr, se);
	LM_CHECK(floor_hits == rays / 2, "camera: %d of %d through", floor_hits, rays);
	LM_CHECK(lit == rays / 2, "shadow rays: %d of %d lit", lit, rays);
	LM_CHECK(under > 1000 && fabs(fr - 0.5) < 4 * se, "particles: %.4f on the floor", fr);
	lm_vpl_set_free(v);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}

LM_TEST(material_alpha_mask_checker)
{
	alpha_case("MASK");
}

LM_TEST(material_alpha_blend_is_a_mask_at_half)
{
	alpha_case("BLEND");
}

/* The same screen through the shadow-map oracle (the depth pass's alpha
 * test): an oblique sun (ortho map) and a point light above (cube map)
 * light the floor through the holes as the ray oracle does, entry by
 * entry but for the maps' texel-wide edges. */
LM_TEST(material_alpha_mask_shadow_maps)
{
	char err[512] = "";
	struct lm_scene *s = alpha_scene("MASK", err, sizeof(err));
	LM_CHECK(s, "load: %s", err);
	struct lm_bvh *bv = lm_bvh_create(s, err, sizeof(err));
	struct lm_gbuffer *g = bv ? lm_gbuffer_create(s, bv, NULL, NULL, 64, 64, err, sizeof(err)) : NULL;
	struct lm_gl *gl = g ? lm_gl_create(LM_GL_AUTO, err, sizeof(err)) : NULL;
	LM_CHECK(gl, "setup: %s", err);
	struct lm_oracle_desc d = { .visibility = LM_VIS_RAYTRACE, .scene = s, .bvh = bv,
				    .dmin = 1e-3f, .cube_size = 512 };
	struct lm_oracle *rt = lm_oracle_create(&d, err, sizeof(err));
	d.visibility = LM_VIS_SHADOWMAP;
	d.gl = gl;
	struct lm_oracle *sm = rt ? lm_oracle_create(&d, err, sizeof(err)) : NULL;
	LM_CHECK(sm && lm_oracle_set_gbuffer(rt, g) == 0 && lm_oracle_set_gbuffer(sm, g) == 0,
		 "oracles: %s", err);
	struct lm_vpl v[2];
	memset(v, 0, sizeof(v));
	v[0] = sun_up(1.0f);
	v[0].nrm[0] = 0.3f;
	v[0].nrm[2] = 0.2f;
	lm_normalize(v[0].nrm);
	v[1].type = LM_VPL_OMNI;
	v[1].pos[0] = 0.2f;
	v[1].pos[1] = 2.0f;
	v[1].pos[2] = 0.1f;
	v[1].nrm[1] = -1;
	v[1].power[0] = v[1].power[1] = v[1].power[2] = 4.0f;
	v[1].cos_outer = v[1].cos_inner = -2.0f;
	lm_oracle_set_vpls(rt, v, 2);
	lm_oracle_set_vpls(sm, v, 2);
	float *a = malloc(64 * 64 * 3 * sizeof(float)), *b = malloc(64 * 64 * 3 * sizeof(float));
	float one[3] = { 1, 1, 1 };
	for (uint32_t j = 0; j < 2; j++) {
		lm_oracle_clear(rt);
		lm_oracle_clear(sm);
		LM_CHECK(lm_oracle_add_columns(rt, &j, one, 1) == 0 && lm_oracle_add_columns(sm, &j, one, 1) == 0,
			 "columns");
		LM_CHECK(lm_oracle_read_image(rt, a) == 0 && lm_oracle_read_image(sm, b) == 0, "read");
		int floor = 0, through = 0, agree = 0, lit_through = 0;
		for (size_t i = 0; i < 64 * 64; i++) {
			const struct lm_gather *p = &g->points[i];
			if (!g->valid[i] || p->pos[1] > 0.25f)
				continue;
			floor++;
			/* does the light's ray from this floor point cross the screen? */
			float dir[3];
			if (j == 0)
				memcpy(dir, v[0].nrm, sizeof(dir));
			else
				for (int k = 0; k < 3; k++)
					dir[k] = v[1].pos[k] - p->pos[k];
			float t = (0.5f - p->pos[1]) / dir[1];
			float x = p->pos[0] + t * dir[0], z = p->pos[2] + t * dir[2];
			if (fabsf(x) >= 1 || fabsf(z) >= 1)
				continue;
			through++;
			int lr = a[3 * i] > 0, ls = b[3 * i] > 0;
			agree += lr == ls;
			lit_through += ls;
		}
		LM_NOTE("%s: %d floor pixels, %d behind the screen: %d lit through its holes by the "
			"shadow maps, %d agree with the rays",
			j ? "point light (cube map)" : "sun (ortho map)", floor, through, lit_through, agree);
		LM_CHECK(through > 200, "only %d floor pixels behind the screen", through);
		LM_CHECK(agree >= 0.95 * through, "shadow maps agree with rays on %d of %d", agree, through);
		/* the camera sees the floor through the holes, so most of these
		 * are lit; a solid screen (no alpha test) would shadow them all */
		LM_CHECK(lit_through > 0.3 * through, "%d of %d lit through the holes", lit_through,
			 through);
	}
	free(a);
	free(b);
	lm_oracle_destroy(sm);
	lm_oracle_destroy(rt);
	lm_gl_destroy(gl);
	lm_gbuffer_free(g);
	lm_bvh_destroy(bv);
	lm_scene_free(s);
}
