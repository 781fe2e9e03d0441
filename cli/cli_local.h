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
int lm_cli_render(int argc, char **argv);   /* cli_render.c */
int lm_cli_compare(int argc, char **argv);  /* cli_compare.c */
int lm_cli_scenes(void);                    /* cli_scenes.c */
int lm_cli_submit(int argc, char **argv);   /* cli_submit.c: a daemon's or farm's client */
int lm_cli_jobs(int argc, char **argv);     /* cli_submit.c */
int lm_cli_workers(int argc, char **argv);  /* cli_submit.c */

/* Numbered outputs (cli_frames.c).  Whether path holds a frame number:
 * 1 (one %d, %4d or %04d), 0 (none), or -1 with err naming the path
 * (another conversion, or two).  lm_cli_frame_path writes the pattern
 * (checked by lm_cli_frame_pattern) with frame into out: 0, or -1 when
 * it does not fit. */
int lm_cli_frame_pattern(const char *path, char *err, size_t errlen);
int lm_cli_frame_path(const char *pattern, int frame, char *out, size_t outlen);

#endif
