/* cli_local.h -- what the files of `lumatrix` share: one entry point per
 * command (cli.c dispatches to them) and the usage text.
 *
 * Each command takes the arguments after its name and returns the
 * process's exit status: 0 done, 1 failed, 2 bad arguments (found before
 * any work).
 */
#ifndef LM_CLI_LOCAL_H
#define LM_CLI_LOCAL_H

#include <stdio.h>

void lm_cli_usage(FILE *f);
/* One command's help ("render", "compare", "scenes", "submit", "jobs"),
 * with its exit codes. */
void lm_cli_usage_command(const char *cmd, FILE *f);
int lm_cli_render(int argc, char **argv);   /* cli_render.c */
int lm_cli_compare(int argc, char **argv);  /* cli_compare.c */
int lm_cli_scenes(int argc, char **argv);   /* cli_scenes.c */
int lm_cli_submit(int argc, char **argv);   /* cli_submit.c: a daemon's or farm's client */
int lm_cli_jobs(int argc, char **argv);     /* cli_submit.c */
int lm_cli_workers(int argc, char **argv);  /* cli_submit.c */

/* The progress line of render and submit (cli.c): stage, the whole
 * job's fraction (the caller keeps it monotonic and at most 1), the
 * elapsed time, an ETA once a twentieth is done, and the estimated error
 * when there is one (>= 0): "columns  44.8 %  12.1 s elapsed, ETA 14.9 s". */
void lm_cli_progress_line(const char *stage, double fraction, double elapsed,
			  double estimated_error, char *out, size_t len);
/* Whether a command's arguments ask for its help (--help or -h). */
int lm_cli_wants_help(int argc, char **argv);

/* Numbered outputs (cli_frames.c).  Whether path holds a frame number:
 * 1 (one %d, %4d or %04d), 0 (none), or -1 with err naming the path
 * (another conversion, or two).  lm_cli_frame_path writes the pattern
 * (checked by lm_cli_frame_pattern) with frame into out: 0, or -1 when
 * it does not fit. */
int lm_cli_frame_pattern(const char *path, char *err, size_t errlen);
int lm_cli_frame_path(const char *pattern, int frame, char *out, size_t outlen);

#endif
