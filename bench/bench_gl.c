/* bench_gl.c -- which GL a render gets here: the EGL devices this machine
 * enumerates (hardware or Mesa's software device, with their DRM node and
 * extensions), then the context lm_gl_create(LM_GL_AUTO) picks, as every
 * render and the daemon would (platform, GL_RENDERER, GL_VERSION).
 *
 * Usage: bench_gl      (exit 0 when a context was made, 1 when none was)
 * bench/gpu.sh starts its report with this.
 */
#include "cli_args.h"
#include "gl.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <stdio.h>
#include <string.h>

static void list_devices(void)
{
	PFNEGLQUERYDEVICESEXTPROC query_devices =
		(PFNEGLQUERYDEVICESEXTPROC)eglGetProcAddress("eglQueryDevicesEXT");
	PFNEGLQUERYDEVICESTRINGEXTPROC query_string =
		(PFNEGLQUERYDEVICESTRINGEXTPROC)eglGetProcAddress("eglQueryDeviceStringEXT");
	EGLDeviceEXT devs[16];
	EGLint n = 0;
	if (!query_devices || !query_string) {
		printf("egl devices: EGL_EXT_device_enumeration not available\n");
		return;
	}
	if (!query_devices(16, devs, &n)) {
		printf("egl devices: eglQueryDevicesEXT failed (0x%x)\n", (unsigned)eglGetError());
		return;
	}
	printf("egl devices: %d\n", (int)n);
	for (EGLint i = 0; i < n; i++) {
		const char *ext = query_string(devs[i], EGL_EXTENSIONS);
		const char *drm = ext && strstr(ext, "EGL_EXT_device_drm")
					  ? query_string(devs[i], EGL_DRM_DEVICE_FILE_EXT)
					  : NULL;
		int soft = ext && strstr(ext, "EGL_MESA_device_software");
		printf("  device %d: %s, drm %s, extensions: %s\n", (int)i,
		       soft ? "software (Mesa)" : "hardware", drm ? drm : "none",
		       ext ? ext : "(none)");
	}
}

int main(int argc, char **argv)
{
	const struct lm_cli_program pg = { "bench_gl", "(no arguments)", NULL, 0, NULL };
	int rc = lm_cli_opts_parse(&pg, argc, argv);
	if (rc)
		return rc < 0 ? 2 : 0;
	char err[1024];
	list_devices();
	struct lm_gl *gl = lm_gl_create(LM_GL_AUTO, err, sizeof(err));
	if (!gl) {
		printf("gl: no context: %s\n", err);
		return 1;
	}
	printf("gl: platform %s, renderer %s, version %s\n", lm_gl_platform(gl),
	       lm_gl_renderer(gl), lm_gl_version(gl));
	lm_gl_destroy(gl);
	return 0;
}
