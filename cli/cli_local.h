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

#endif
