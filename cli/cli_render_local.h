/* cli_render_local.h -- what the two files of `lumatrix render` share:
 * the command's state (struct render_cmd) and its argument step
 * (cli_render_args.c), which cli_render.c's lm_cli_render runs before any
 * work.
 */
#ifndef LM_CLI_RENDER_LOCAL_H
#define LM_CLI_RENDER_LOCAL_H

#include "image.h"
#include "render.h"

#include <jansson.h>

#define RENDER_MAX_OUTPUTS 16

struct cli {
	const char *outputs[RENDER_MAX_OUTPUTS];
	int is_error[RENDER_MAX_OUTPUTS]; /* an error-image output (is_error_output) */
	int noutputs;
	struct lm_image *error_image; /* the latest estimated error image, or NULL */
	int numbered;            /* some output holds a frame number (cli_frames.c) */
	int frames_given;        /* --frames was given */
	json_t *frames;          /* frames mode: one entry per finished frame (--stats) */
	float exposure;
	struct lm_exr_options exr;
	long progress_every;
	int quiet, isatty;
	double last_print;
	double t0;               /* the render's start, for elapsed and ETA */
	double shown;            /* the largest fraction shown: progress never goes back */
	char last_key[48];       /* a pipe's last line: its stage and whole percent */
	long updates;
	int write_failed;
};

/* One render command: its options, and what the steps pass on. */
struct render_cmd {
	struct lm_render_params p;
	struct cli c;
	const char *scene_name, *stats_path;
	int gl_api;
	int method_given;        /* --method was given */
	int target_given;        /* --target-error was given */
	int frames;              /* the render is of frames (lm_render_frames) */
	const char *camera;      /* --camera NAME|INDEX|auto, or NULL (auto) */
	char vis_why[160];       /* why the visibility was chosen; empty if given */
	double t_load, t_bvh, t_encode;
};

/* argv[*i] and, if it takes one, its value (then *i moves past it).
 * Returns 0, or 2 after printing why. */
int lm_cli_render_option(struct render_cmd *r, int argc, char **argv, int *i);
/* Everything that can be refused before any work: the scene argument,
 * the outputs, the renderer's limits (the one resolve).  Returns 0, or 2
 * after printing why. */
int lm_cli_render_check(struct render_cmd *r);

#endif
