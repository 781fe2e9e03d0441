/* farm_events.c -- a farm job's event log in Redis (farm.h): a line
 * appended on its own (lmd_farm_event), or built for a script that
 * appends it with the change it records (lmd_farm_event_line). */
#include "farm.h"
#include "jobs.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

static double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void event_vline(char *line, size_t len, const char *kind, const char *fmt, va_list ap)
{
	char detail[600] = "";
	if (fmt)
		vsnprintf(detail, sizeof(detail), fmt, ap);
	for (char *c = detail; *c; c++)
		if (*c == '\n' || *c == '\t')
			*c = ' ';
	snprintf(line, len, "%.3f\t%s\t%s\n", wall_now(), kind, detail);
}

void lmd_farm_event_line(char *buf, size_t len, const char *kind, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	event_vline(buf, len, kind, fmt, ap);
	va_end(ap);
}

int lmd_farm_event(struct lmd_redis *r, const char *id, const char *tag, const char *kind,
		   const char *fmt, ...)
{
	static const char lua[] =
		"if redis.call('EXISTS', KEYS[1]) == 0 then return 0 end "
		"if ARGV[2] ~= '' then "
		"  if redis.call('HSETNX', KEYS[1], 'evtag:' .. ARGV[2], '1') == 0 then return 0 end "
		"end "
		"local e = redis.call('HGET', KEYS[1], 'events') or '' "
		"if #e + #ARGV[1] > tonumber(ARGV[3]) then return 0 end "
		"redis.call('HSET', KEYS[1], 'events', e .. ARGV[1]) return 1";
	char line[800], key[96], max[16];
	va_list ap;
	va_start(ap, fmt);
	event_vline(line, sizeof(line), kind, fmt, ap);
	va_end(ap);
	snprintf(key, sizeof(key), "lm:job:%s", id);
	snprintf(max, sizeof(max), "%d", LMD_EVENTS_MAX);
	const char *argv[] = { "EVAL", lua, "1", key, line, tag ? tag : "", max };
	size_t lens[7];
	for (int i = 0; i < 7; i++)
		lens[i] = strlen(argv[i]);
	redisReply *rep = lmd_redis_cmdv(r, 7, argv, lens);
	int added = rep && rep->type == REDIS_REPLY_INTEGER && rep->integer == 1;
	if (rep)
		freeReplyObject(rep);
	return added;
}
