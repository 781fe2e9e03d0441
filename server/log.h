/* log.h -- the daemon's structured logs: one line per event on stderr,
 *   ts=2024-05-01T12:00:00.123Z level=info msg="job done" job=j-3 ...
 * key=value pairs after the message (logfmt), so logs grep and parse.
 *
 * Threads: lmd_log may be called from any thread; each line is written with
 * one write(2), so lines never interleave.  The level threshold is set once
 * by main (lmd_log_set_level) before any thread starts.
 */
#ifndef LMD_LOG_H
#define LMD_LOG_H

enum lmd_log_level { LMD_LOG_DEBUG = 0, LMD_LOG_INFO, LMD_LOG_WARN, LMD_LOG_ERROR };

void lmd_log_set_level(enum lmd_log_level l);
/* fmt is the key=value tail ("job=%s state=%s"); msg is quoted for you. */
void lmd_log(enum lmd_log_level l, const char *msg, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));

#endif
