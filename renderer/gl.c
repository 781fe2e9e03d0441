/* gl.c -- headless GL contexts (EGL device, EGL surfaceless, OSMesa), the
 * entry-point table and shader programs.  See gl.h.
 *
 * The entry points are process-global pointers, (re)loaded by every
 * lm_gl_create through the platform's proc-address function.  Mesa and
 * NVIDIA return context-independent pointers for one driver, so several
 * contexts of one platform on several threads share them; mixing
 * platforms in one process at the same time is not supported.
 */
#include "gl.h"
#include "util.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* libOSMesa's API, declared here rather than through <GL/osmesa.h>, which
 * pulls in the compatibility-profile <GL/gl.h>. */
typedef struct osmesa_context *OSMesaContext;
typedef void (*OSMESAproc)(void);
OSMesaContext OSMesaCreateContextAttribs(const int *attribList, OSMesaContext sharelist);
GLboolean OSMesaMakeCurrent(OSMesaContext ctx, void *buffer, GLenum type, GLsizei width,
			    GLsizei height);
void OSMesaDestroyContext(OSMesaContext ctx);
OSMESAproc OSMesaGetProcAddress(const char *funcName);
#define OSMESA_FORMAT 0x22
#define OSMESA_DEPTH_BITS 0x30
#define OSMESA_PROFILE 0x33
#define OSMESA_CORE_PROFILE 0x34
#define OSMESA_CONTEXT_MAJOR_VERSION 0x36
#define OSMESA_CONTEXT_MINOR_VERSION 0x37

#define LM_GL_DEFINE(type, name) type lm_##name;
LM_GL_FUNCS(LM_GL_DEFINE)
#undef LM_GL_DEFINE

struct lm_gl {
	const char *platform;
	EGLDisplay dpy;
	EGLContext ctx;
	OSMesaContext osmesa;
	unsigned char osmesa_buf[4 * 4 * 4];
	char renderer[256], version[256];
};

typedef void (*lm_glproc)(void);

static int load_entry_points(lm_glproc (*getproc)(const char *), char *err, size_t errlen)
{
#define LM_GL_LOAD(type, name)                                                   \
	lm_##name = (type)getproc(#name);                                        \
	if (!lm_##name) {                                                        \
		lm_seterr(err, errlen, "GL entry point %s not found", #name);    \
		return -ENOSYS;                                                  \
	}
	LM_GL_FUNCS(LM_GL_LOAD)
#undef LM_GL_LOAD
	return 0;
}

static lm_glproc egl_getproc(const char *name)
{
	return (lm_glproc)eglGetProcAddress(name);
}

static lm_glproc osmesa_getproc(const char *name)
{
	return (lm_glproc)OSMesaGetProcAddress(name);
}

static const char *egl_errstr(void)
{
	static __thread char buf[32];
	snprintf(buf, sizeof(buf), "EGL error 0x%x", (unsigned)eglGetError());
	return buf;
}

/* Creates a 4.5 core context on an initialised display and makes it
 * current without a surface. */
static int egl_context(struct lm_gl *gl, char *err, size_t errlen)
{
	EGLint major, minor, n = 0;
	EGLConfig cfg = NULL;
	if (!eglInitialize(gl->dpy, &major, &minor)) {
		lm_seterr(err, errlen, "eglInitialize: %s", egl_errstr());
		return -ENODEV;
	}
	if (!eglBindAPI(EGL_OPENGL_API)) {
		lm_seterr(err, errlen, "eglBindAPI(OpenGL): %s", egl_errstr());
		return -ENODEV;
	}
	const EGLint cattr[] = { EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE,
				 EGL_OPENGL_BIT, EGL_NONE };
	if (!eglChooseConfig(gl->dpy, cattr, &cfg, 1, &n) || n < 1)
		cfg = NULL; /* EGL_KHR_no_config_context: a context without one */
	const EGLint attr[] = { EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 5,
				EGL_CONTEXT_OPENGL_PROFILE_MASK,
				EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE };
	gl->ctx = eglCreateContext(gl->dpy, cfg, EGL_NO_CONTEXT, attr);
	if (gl->ctx == EGL_NO_CONTEXT) {
		lm_seterr(err, errlen, "eglCreateContext(4.5 core): %s", egl_errstr());
		return -ENODEV;
	}
	if (!eglMakeCurrent(gl->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, gl->ctx)) {
		lm_seterr(err, errlen, "eglMakeCurrent (surfaceless): %s", egl_errstr());
		return -ENODEV;
	}
	return load_entry_points(egl_getproc, err, errlen);
}

static void egl_release(struct lm_gl *gl)
{
	if (gl->dpy != EGL_NO_DISPLAY) {
		eglMakeCurrent(gl->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
		if (gl->ctx != EGL_NO_CONTEXT)
			eglDestroyContext(gl->dpy, gl->ctx);
		/* eglTerminate would tear down a display other threads' contexts
		 * may share (displays are per device, not per context). */
	}
	gl->dpy = EGL_NO_DISPLAY;
	gl->ctx = EGL_NO_CONTEXT;
}

/* A hardware EGL device (not Mesa's software device). */
static int try_egl_device(struct lm_gl *gl, char *err, size_t errlen)
{
	PFNEGLQUERYDEVICESEXTPROC query_devices =
		(PFNEGLQUERYDEVICESEXTPROC)eglGetProcAddress("eglQueryDevicesEXT");
	PFNEGLQUERYDEVICESTRINGEXTPROC query_string =
		(PFNEGLQUERYDEVICESTRINGEXTPROC)eglGetProcAddress("eglQueryDeviceStringEXT");
	PFNEGLGETPLATFORMDISPLAYEXTPROC get_display =
		(PFNEGLGETPLATFORMDISPLAYEXTPROC)eglGetProcAddress("eglGetPlatformDisplayEXT");
	EGLDeviceEXT devs[16];
	EGLint n = 0;
	if (!query_devices || !query_string || !get_display) {
		lm_seterr(err, errlen, "egl-device: EGL_EXT_device_enumeration not available");
		return -ENODEV;
	}
	if (!query_devices(16, devs, &n) || n == 0) {
		lm_seterr(err, errlen, "egl-device: no EGL devices");
		return -ENODEV;
	}
	for (EGLint i = 0; i < n; i++) {
		const char *ext = query_string(devs[i], EGL_EXTENSIONS);
		if (ext && strstr(ext, "EGL_MESA_device_software"))
			continue;
		gl->dpy = get_display(EGL_PLATFORM_DEVICE_EXT, devs[i], NULL);
		if (gl->dpy == EGL_NO_DISPLAY)
			continue;
		if (egl_context(gl, err, errlen) == 0) {
			gl->platform = "egl-device";
			return 0;
		}
		egl_release(gl);
	}
	lm_seterr(err, errlen, "egl-device: no hardware device gave a 4.5 core context");
	return -ENODEV;
}

static int try_egl_surfaceless(struct lm_gl *gl, char *err, size_t errlen)
{
	PFNEGLGETPLATFORMDISPLAYEXTPROC get_display =
		(PFNEGLGETPLATFORMDISPLAYEXTPROC)eglGetProcAddress("eglGetPlatformDisplayEXT");
	if (!get_display) {
		lm_seterr(err, errlen, "egl-surfaceless: eglGetPlatformDisplayEXT missing");
		return -ENODEV;
	}
	gl->dpy = get_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, NULL);
	if (gl->dpy == EGL_NO_DISPLAY) {
		lm_seterr(err, errlen, "egl-surfaceless: no display: %s", egl_errstr());
		return -ENODEV;
	}
	char sub[256] = "";
	if (egl_context(gl, sub, sizeof(sub)) != 0) {
		lm_seterr(err, errlen, "egl-surfaceless: %s", sub);
		egl_release(gl);
		return -ENODEV;
	}
	gl->platform = "egl-surfaceless";
	return 0;
}

static int try_osmesa(struct lm_gl *gl, char *err, size_t errlen)
{
	const int attr[] = { OSMESA_FORMAT, GL_RGBA, OSMESA_DEPTH_BITS, 24, OSMESA_PROFILE,
			     OSMESA_CORE_PROFILE, OSMESA_CONTEXT_MAJOR_VERSION, 4,
			     OSMESA_CONTEXT_MINOR_VERSION, 5, 0 };
	gl->osmesa = OSMesaCreateContextAttribs(attr, NULL);
	if (!gl->osmesa) {
		lm_seterr(err, errlen, "osmesa: cannot create a 4.5 core context");
		return -ENODEV;
	}
	if (!OSMesaMakeCurrent(gl->osmesa, gl->osmesa_buf, GL_UNSIGNED_BYTE, 4, 4)) {
		lm_seterr(err, errlen, "osmesa: OSMesaMakeCurrent failed");
		OSMesaDestroyContext(gl->osmesa);
		gl->osmesa = NULL;
		return -ENODEV;
	}
	int rc = load_entry_points(osmesa_getproc, err, errlen);
	if (rc) {
		OSMesaDestroyContext(gl->osmesa);
		gl->osmesa = NULL;
		return rc;
	}
	gl->platform = "osmesa";
	return 0;
}

struct lm_gl *lm_gl_create(enum lm_gl_api api, char *err, size_t errlen)
{
	struct lm_gl *gl = calloc(1, sizeof(*gl));
	char e1[256] = "", e2[256] = "", e3[256] = "";
	int ok = 0;
	if (!gl) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	gl->dpy = EGL_NO_DISPLAY;
	gl->ctx = EGL_NO_CONTEXT;
	if (api == LM_GL_AUTO || api == LM_GL_EGL) {
		ok = try_egl_device(gl, e1, sizeof(e1)) == 0 ||
		     try_egl_surfaceless(gl, e2, sizeof(e2)) == 0;
	}
	if (!ok && (api == LM_GL_AUTO || api == LM_GL_OSMESA))
		ok = try_osmesa(gl, e3, sizeof(e3)) == 0;
	if (!ok) {
		lm_seterr(err, errlen, "no headless GL 4.5 context: %s%s%s%s%s", e1,
			  *e1 && (*e2 || *e3) ? "; " : "", e2, *e2 && *e3 ? "; " : "", e3);
		free(gl);
		return NULL;
	}
	const char *r = (const char *)glGetString(GL_RENDERER);
	const char *v = (const char *)glGetString(GL_VERSION);
	snprintf(gl->renderer, sizeof(gl->renderer), "%s", r ? r : "?");
	snprintf(gl->version, sizeof(gl->version), "%s", v ? v : "?");
	return gl;
}

void lm_gl_destroy(struct lm_gl *gl)
{
	if (!gl)
		return;
	if (gl->osmesa)
		OSMesaDestroyContext(gl->osmesa);
	else
		egl_release(gl);
	free(gl);
}

int lm_gl_make_current(struct lm_gl *gl, char *err, size_t errlen)
{
	if (gl->osmesa) {
		if (!OSMesaMakeCurrent(gl->osmesa, gl->osmesa_buf, GL_UNSIGNED_BYTE, 4, 4)) {
			lm_seterr(err, errlen, "osmesa: OSMesaMakeCurrent failed");
			return -EIO;
		}
		return 0;
	}
	if (!eglMakeCurrent(gl->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, gl->ctx)) {
		lm_seterr(err, errlen, "eglMakeCurrent: %s", egl_errstr());
		return -EIO;
	}
	return 0;
}

void lm_gl_release(struct lm_gl *gl)
{
	if (gl->osmesa)
		OSMesaMakeCurrent(NULL, NULL, 0, 0, 0);
	else
		eglMakeCurrent(gl->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
}

const char *lm_gl_platform(const struct lm_gl *gl) { return gl->platform; }
const char *lm_gl_renderer(const struct lm_gl *gl) { return gl->renderer; }
const char *lm_gl_version(const struct lm_gl *gl) { return gl->version; }

int lm_gl_api_parse(const char *s)
{
	if (!strcmp(s, "auto"))
		return LM_GL_AUTO;
	if (!strcmp(s, "egl"))
		return LM_GL_EGL;
	if (!strcmp(s, "osmesa"))
		return LM_GL_OSMESA;
	return -1;
}

/* Reads a shader file, pasting '#include "x"' lines (one level deep is
 * enough for our shaders, but nesting works up to a depth of 4). */
static char *load_source(const char *dir, const char *file, int depth, char *err, size_t errlen)
{
	char path[1024];
	snprintf(path, sizeof(path), "%s/%s", dir, file);
	char *src = lm_read_file(path, NULL, err, errlen);
	if (!src || depth > 4)
		return src;
	size_t cap = strlen(src) + 1, len = 0;
	char *out = malloc(cap);
	if (!out) {
		free(src);
		return NULL;
	}
	for (char *line = src; *line;) {
		char *nl = strchr(line, '\n');
		size_t ll = nl ? (size_t)(nl - line + 1) : strlen(line);
		char inc[256];
		const char *piece = line;
		size_t plen = ll;
		char *sub = NULL;
		if (sscanf(line, "#include \"%255[^\"]\"", inc) == 1) {
			sub = load_source(dir, inc, depth + 1, err, errlen);
			if (!sub) {
				free(src);
				free(out);
				return NULL;
			}
			piece = sub;
			plen = strlen(sub);
		}
		if (len + plen + 2 > cap) {
			cap = (len + plen + 2) * 2;
			char *t = realloc(out, cap);
			if (!t) {
				free(sub);
				free(src);
				free(out);
				return NULL;
			}
			out = t;
		}
		memcpy(out + len, piece, plen);
		len += plen;
		if (sub)
			out[len++] = '\n';
		free(sub);
		line += ll;
	}
	out[len] = 0;
	free(src);
	return out;
}

static GLenum stage_of(const char *file)
{
	const char *dot = strrchr(file, '.');
	if (!dot)
		return 0;
	if (!strcmp(dot, ".vert"))
		return GL_VERTEX_SHADER;
	if (!strcmp(dot, ".frag"))
		return GL_FRAGMENT_SHADER;
	if (!strcmp(dot, ".comp"))
		return GL_COMPUTE_SHADER;
	if (!strcmp(dot, ".geom"))
		return GL_GEOMETRY_SHADER;
	return 0;
}

GLuint lm_gl_program(const char *shader_dir, const char *const *files, size_t nfiles,
		     char *err, size_t errlen)
{
	GLuint prog = glCreateProgram();
	GLuint shaders[8];
	size_t ns = 0;
	GLint ok = 0;
	char log[2048];
	if (!shader_dir)
		shader_dir = LM_SHADER_DIR;
	for (size_t i = 0; i < nfiles && i < 8; i++) {
		GLenum stage = stage_of(files[i]);
		if (!stage) {
			lm_seterr(err, errlen, "shader %s: unknown stage (extension)", files[i]);
			goto fail;
		}
		char *src = load_source(shader_dir, files[i], 0, err, errlen);
		if (!src)
			goto fail;
		GLuint sh = glCreateShader(stage);
		const GLchar *s = src;
		glShaderSource(sh, 1, &s, NULL);
		glCompileShader(sh);
		free(src);
		shaders[ns++] = sh;
		glGetShaderiv(sh, GL_COMPILE_STATUS, &ok);
		if (!ok) {
			glGetShaderInfoLog(sh, sizeof(log), NULL, log);
			lm_seterr(err, errlen, "shader %s/%s failed to compile: %s", shader_dir,
				  files[i], log);
			goto fail;
		}
		glAttachShader(prog, sh);
	}
	glLinkProgram(prog);
	glGetProgramiv(prog, GL_LINK_STATUS, &ok);
	if (!ok) {
		glGetProgramInfoLog(prog, sizeof(log), NULL, log);
		lm_seterr(err, errlen, "shader program (%s...) failed to link: %s", files[0], log);
		goto fail;
	}
	for (size_t i = 0; i < ns; i++)
		glDeleteShader(shaders[i]);
	return prog;
fail:
	for (size_t i = 0; i < ns; i++)
		glDeleteShader(shaders[i]);
	glDeleteProgram(prog);
	return 0;
}
