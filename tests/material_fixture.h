/* material_fixture.h -- what the material tests (tests/test_material*.c)
 * share: a glTF builder (one binary buffer, views and accessors as JSON,
 * PNG images encoded with libspng, the unit quad in y = 0 facing +Y with
 * uv = ((x + 1) / 2, (z + 1) / 2)), the sun straight above, and a camera
 * straight down on the quad. */
#ifndef LM_MATERIAL_FIXTURE_H
#define LM_MATERIAL_FIXTURE_H

#include <stddef.h>

#include "vpl.h"

struct lm_scene;

#define PI 3.14159265358979323846

struct gb {
	unsigned char *bin;
	size_t len;
	char views[8192], accs[8192], images[2048];
	int nviews, naccs, nimages;
};

/* A bufferView of n bytes of data; returns its index (-1 out of memory). */
int gb_view(struct gb *b, const void *data, size_t n);
/* An accessor of count elements of type ("VEC3") with componentType
 * ctype (minmax: more members, or NULL); returns its index. */
int gb_acc(struct gb *b, const void *data, size_t n, int ctype, int count, const char *type,
	   int normalized, const char *minmax);
/* An image (PNG in a bufferView) of w x h RGBA texels; returns its index. */
int gb_image(struct gb *b, int w, int h, const unsigned char *rgba);
/* The quad's attributes at y (half-size half): the "attributes" JSON body
 * in attrs; returns the index accessor. */
int gb_quad(struct gb *b, float y, float half, char *attrs, size_t alen);
/* The glb of body (meshes, materials, textures, samplers, nodes, scenes...
 * as JSON members) with b's buffer, views, accessors and images, loaded;
 * b is emptied.  NULL with err on failure. */
struct lm_scene *gb_load(struct gb *b, const char *body, char *err, size_t errlen);
/* The sun straight above: one directional VPL of irradiance E. */
struct lm_vpl sun_up(float E);

/* A camera straight down on the quad (a "cameras" member). */
extern const char *const CAMERA_DOWN;
/* node 1: that camera at (0, 3, 0) looking down -Y (rotation -90 degrees about x) */
#define CAMERA_NODE "{\"camera\":0,\"translation\":[0,3,0],\"rotation\":[-0.7071068,0,0,0.7071068]}"

#endif
