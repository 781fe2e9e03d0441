/* gl.h -- headless OpenGL 4.5 core contexts and the GL entry points.
 *
 * Platforms, tried in this order by LM_GL_AUTO:
 *   egl-device       EGL_EXT_platform_device on a hardware driver (NVIDIA, ...)
 *   egl-surfaceless  Mesa's EGL_PLATFORM_SURFACELESS_MESA (llvmpipe here)
 *   osmesa           libOSMesa, the fallback
 * A context is created current on the calling thread and is current on
 * one thread at a time: lm_gl_release on the thread that has it, then
 * lm_gl_make_current on another, moves it.  The daemon lends a context to
 * a job thread with a lease (server/render_worker.h): the holder makes it
 * current, releases it before handing the lease back, and nothing else
 * touches the context, its GL objects or the oracles cached on it
 * meanwhile.  Entry points are loaded through the platform's
 * proc-address function (libOSMesa does not export everything).
 *
 * Shader programs: lm_gl_program builds one from files in the shader
 * folder; a compile or link failure returns 0 and puts the info log in err.
 */
#ifndef LM_GL_H
#define LM_GL_H

#include <stddef.h>
#include "gl_funcs.h"

enum lm_gl_api { LM_GL_AUTO = 0, LM_GL_EGL, LM_GL_OSMESA };

struct lm_gl;

/* Returns a context current on this thread, or NULL with err set (which
 * platforms were tried and why each failed). */
struct lm_gl *lm_gl_create(enum lm_gl_api api, char *err, size_t errlen);
void lm_gl_destroy(struct lm_gl *gl);

/* Makes gl current on the calling thread (it must not be current on
 * another).  Returns 0, or -EIO with err set. */
int lm_gl_make_current(struct lm_gl *gl, char *err, size_t errlen);
/* Leaves the calling thread without a current context (gl was current on
 * it). */
void lm_gl_release(struct lm_gl *gl);

const char *lm_gl_platform(const struct lm_gl *gl); /* "egl-device", ... */
const char *lm_gl_renderer(const struct lm_gl *gl); /* GL_RENDERER */
const char *lm_gl_version(const struct lm_gl *gl);  /* GL_VERSION */

/* Parses "auto", "egl", "osmesa"; -1 if unknown. */
int lm_gl_api_parse(const char *s);

/* Compiles and links the shaders named (files under shader_dir, NULL:
 * LM_SHADER_DIR), stage by extension: .vert .frag .comp .geom.  A file
 * may start with lines '#include "x.glsl"' which are pasted in.  Returns
 * the program, or 0 with the file name and info log in err. */
GLuint lm_gl_program(const char *shader_dir, const char *const *files, size_t nfiles,
		     char *err, size_t errlen);

#endif
