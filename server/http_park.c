/* http_park.c -- suspended connections and the thread that resumes them;
 * see http_park.h.
 *
 * Owns: the waiter list (p->mu) and one job reference per waiter.  The
 * park thread sleeps on p->cv until a kick or the nearest deadline, then
 * takes the waiters that are due off the list and resumes them with the
 * lock released (MHD_resume_connection takes MHD's own locks).
 */
#include "http_park.h"
#include "jobs.h"
#include "util.h"

#include <errno.h>
#include <math.h>
#include <microhttpd.h>
#include <pthread.h>
#include <stdlib.h>
#include <time.h>

struct waiter {
	struct waiter *next;
	struct MHD_Connection *conn;
	struct lmd_job *job;
	uint64_t seq;
	double deadline;
};

struct lmd_park {
	pthread_mutex_t mu;
	pthread_cond_t cv;
	struct waiter *head;
	size_t n;
	int kicked, closed, stop;
	pthread_t tid;
};

static void resume_list(struct waiter *w)
{
	while (w) {
		struct waiter *next = w->next;
		MHD_resume_connection(w->conn);
		lmd_job_put(w->job);
		free(w);
		w = next;
	}
}

static void *park_main(void *arg)
{
	struct lmd_park *p = arg;
	pthread_mutex_lock(&p->mu);
	while (!p->stop) {
		double now = lm_now(), next = now + 1.0;
		struct waiter *due = NULL;
		for (struct waiter **l = &p->head; *l;) {
			struct waiter *w = *l;
			if (p->closed || now >= w->deadline || lmd_job_seq(w->job) != w->seq) {
				*l = w->next;
				w->next = due;
				due = w;
				p->n--;
			} else {
				if (w->deadline < next)
					next = w->deadline;
				l = &w->next;
			}
		}
		if (due) {
			pthread_mutex_unlock(&p->mu);
			resume_list(due);
			pthread_mutex_lock(&p->mu);
			continue;
		}
		if (!p->kicked) {
			/* the clock pthread_cond_timedwait uses by default */
			struct timespec ts;
			clock_gettime(CLOCK_REALTIME, &ts);
			double wait = next - now, s = floor(wait);
			ts.tv_sec += (time_t)s;
			ts.tv_nsec += (long)((wait - s) * 1e9);
			if (ts.tv_nsec >= 1000000000L) {
				ts.tv_sec++;
				ts.tv_nsec -= 1000000000L;
			}
			pthread_cond_timedwait(&p->cv, &p->mu, &ts);
		}
		p->kicked = 0;
	}
	pthread_mutex_unlock(&p->mu);
	return NULL;
}

struct lmd_park *lmd_park_start(char *err, size_t errlen)
{
	struct lmd_park *p = calloc(1, sizeof(*p));
	if (!p) {
		lm_seterr(err, errlen, "out of memory");
		return NULL;
	}
	pthread_mutex_init(&p->mu, NULL);
	pthread_cond_init(&p->cv, NULL);
	if (pthread_create(&p->tid, NULL, park_main, p)) {
		lm_seterr(err, errlen, "cannot start the long-poll thread");
		pthread_cond_destroy(&p->cv);
		pthread_mutex_destroy(&p->mu);
		free(p);
		return NULL;
	}
	return p;
}

void lmd_park_add(struct lmd_park *p, struct MHD_Connection *conn, struct lmd_job *j,
		  uint64_t seq, double deadline)
{
	struct waiter *w = malloc(sizeof(*w));
	MHD_suspend_connection(conn);
	pthread_mutex_lock(&p->mu);
	if (!w || p->closed) {
		/* resumed at once: the handler runs again and answers */
		pthread_mutex_unlock(&p->mu);
		free(w);
		MHD_resume_connection(conn);
		return;
	}
	lmd_job_get(j);
	*w = (struct waiter){ .next = p->head, .conn = conn, .job = j, .seq = seq,
			      .deadline = deadline };
	p->head = w;
	p->n++;
	p->kicked = 1;
	pthread_cond_signal(&p->cv);
	pthread_mutex_unlock(&p->mu);
}

void lmd_park_kick(void *arg)
{
	struct lmd_park *p = arg;
	pthread_mutex_lock(&p->mu);
	if (p->n) {
		p->kicked = 1;
		pthread_cond_signal(&p->cv);
	}
	pthread_mutex_unlock(&p->mu);
}

/* Takes every waiter off the list (marking the park closed when asked) and
 * resumes them outside the lock. */
static void park_release_all(struct lmd_park *p, int close)
{
	pthread_mutex_lock(&p->mu);
	if (close)
		p->closed = 1;
	struct waiter *all = p->head;
	p->head = NULL;
	p->n = 0;
	pthread_mutex_unlock(&p->mu);
	resume_list(all);
}

void lmd_park_flush(struct lmd_park *p)
{
	park_release_all(p, 0);
}

void lmd_park_close(struct lmd_park *p)
{
	park_release_all(p, 1);
}

size_t lmd_park_count(struct lmd_park *p)
{
	pthread_mutex_lock(&p->mu);
	size_t n = p->n;
	pthread_mutex_unlock(&p->mu);
	return n;
}

void lmd_park_stop(struct lmd_park *p)
{
	if (!p)
		return;
	lmd_park_close(p);
	pthread_mutex_lock(&p->mu);
	p->stop = 1;
	pthread_cond_signal(&p->cv);
	pthread_mutex_unlock(&p->mu);
	pthread_join(p->tid, NULL);
	pthread_cond_destroy(&p->cv);
	pthread_mutex_destroy(&p->mu);
	free(p);
}
