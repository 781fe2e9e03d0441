/* metrics.c -- the Prometheus text of GET /metrics; see metrics.h.
 *
 * Owns nothing: every figure is read from its owner at the time of the
 * request, one section per owner, into a memory stream.
 */
#include "metrics.h"
#include "jobs.h"
#include "queue.h"
#include "render_worker.h"
#include "scenes.h"

#include <stdlib.h>

static void write_jobs(FILE *f, const struct lmd_metrics_sources *s)
{
	size_t counts[LMD_NSTATES];
	lmd_jobs_counts(s->jobs, counts);
	fprintf(f, "# HELP lumatrix_jobs Jobs kept by the daemon, by state.\n"
		   "# TYPE lumatrix_jobs gauge\n");
	for (int k = 0; k < LMD_NSTATES; k++)
		fprintf(f, "lumatrix_jobs{state=\"%s\"} %zu\n", lmd_job_state_name(k), counts[k]);
	fprintf(f, "# HELP lumatrix_queue_length Jobs waiting for a render thread.\n"
		   "# TYPE lumatrix_queue_length gauge\nlumatrix_queue_length %zu\n",
		lmd_queue_length(s->queue));
}

static void write_workers(FILE *f, const struct lmd_worker_metrics *m)
{
	fprintf(f, "# HELP lumatrix_render_threads Render contexts (GL), lent to one job at a time.\n"
		   "# TYPE lumatrix_render_threads gauge\nlumatrix_render_threads %zu\n"
		   "# TYPE lumatrix_render_threads_busy gauge\nlumatrix_render_threads_busy %zu\n"
		   "# TYPE lumatrix_render_threads_gl gauge\nlumatrix_render_threads_gl %zu\n"
		   "# TYPE lumatrix_render_leases_total counter\nlumatrix_render_leases_total %zu\n"
		   "# HELP lumatrix_render_wait_seconds_total Time jobs waited for a render context.\n"
		   "# TYPE lumatrix_render_wait_seconds_total counter\nlumatrix_render_wait_seconds_total %.6f\n"
		   "# HELP lumatrix_job_threads Job threads (the CPU stages: VPLs, G-buffer, clustering).\n"
		   "# TYPE lumatrix_job_threads gauge\nlumatrix_job_threads %zu\n"
		   "# TYPE lumatrix_jobs_running gauge\nlumatrix_jobs_running %zu\n"
		   "# TYPE lumatrix_encodes_pending gauge\nlumatrix_encodes_pending %zu\n"
		   "# TYPE lumatrix_encodes_total counter\nlumatrix_encodes_total %zu\n",
		m->threads, m->busy, m->gl_ready, m->leases, m->device_wait_seconds, m->job_threads,
		m->jobs_running, m->encodes_pending, m->encodes_done);
	fprintf(f, "# HELP lumatrix_anim_frames_total Animation frames finished by frames jobs.\n"
		   "# TYPE lumatrix_anim_frames_total counter\nlumatrix_anim_frames_total %zu\n",
		m->anim_frames);
}

static void write_stages(FILE *f, const struct lmd_worker_metrics *m)
{
	fprintf(f, "# HELP lumatrix_stage_seconds Time spent in each render stage by finished jobs.\n"
		   "# TYPE lumatrix_stage_seconds summary\n");
	for (int k = 0; k < LMD_METRIC_STAGES; k++)
		fprintf(f, "lumatrix_stage_seconds_sum{stage=\"%s\"} %.6f\n"
			   "lumatrix_stage_seconds_count{stage=\"%s\"} %zu\n",
			lmd_metric_stage_name(k), m->stage_seconds[k], lmd_metric_stage_name(k),
			m->stage_count);
	fprintf(f, "# TYPE lumatrix_columns_rendered_total counter\nlumatrix_columns_rendered_total %zu\n"
		   "# TYPE lumatrix_column_seconds_total counter\nlumatrix_column_seconds_total %.6f\n"
		   "# HELP lumatrix_columns_per_second Columns rendered per second of column stage.\n"
		   "# TYPE lumatrix_columns_per_second gauge\nlumatrix_columns_per_second %.3f\n",
		m->columns, m->column_seconds,
		m->column_seconds > 0 ? m->columns / m->column_seconds : 0.0);
}

static void write_memory(FILE *f, const struct lmd_metrics_sources *s,
			 const struct lmd_worker_metrics *m)
{
	size_t bytes, resident, evictions;
	lmd_scenes_stats(s->scenes, &bytes, &resident, &evictions);
	fprintf(f, "# TYPE lumatrix_scene_resident_bytes gauge\nlumatrix_scene_resident_bytes %zu\n"
		   "# TYPE lumatrix_scenes_resident gauge\nlumatrix_scenes_resident %zu\n"
		   "# TYPE lumatrix_scene_evictions_total counter\nlumatrix_scene_evictions_total %zu\n",
		bytes, resident, evictions);
	fprintf(f, "# TYPE lumatrix_vpl_cache_hits_total counter\nlumatrix_vpl_cache_hits_total %zu\n"
		   "# TYPE lumatrix_vpl_cache_misses_total counter\nlumatrix_vpl_cache_misses_total %zu\n",
		m->vpl_cache_hits, m->vpl_cache_misses);
	fprintf(f, "# HELP lumatrix_result_bytes Bytes of job images (pixels and encodings) held.\n"
		   "# TYPE lumatrix_result_bytes gauge\nlumatrix_result_bytes %zu\n"
		   "# TYPE lumatrix_result_budget_bytes gauge\nlumatrix_result_budget_bytes %zu\n",
		lmd_jobs_enforce_budget(s->jobs), lmd_jobs_result_budget(s->jobs));
}

static void write_http(FILE *f, const struct lmd_metrics_sources *s)
{
	const struct lmd_gate_stats *gs = &s->gate;
	fprintf(f, "# HELP lumatrix_http_connections_pending Connections still sending their headers.\n"
		   "# TYPE lumatrix_http_connections_pending gauge\nlumatrix_http_connections_pending %zu\n"
		   "# TYPE lumatrix_http_connections_accepted_total counter\nlumatrix_http_connections_accepted_total %zu\n"
		   "# HELP lumatrix_http_connections_refused_total Connections closed by the gate, by reason.\n"
		   "# TYPE lumatrix_http_connections_refused_total counter\n"
		   "lumatrix_http_connections_refused_total{reason=\"limit\"} %zu\n"
		   "lumatrix_http_connections_refused_total{reason=\"framing\"} %zu\n"
		   "lumatrix_http_connections_refused_total{reason=\"header_timeout\"} %zu\n"
		   "# TYPE lumatrix_http_requests_waiting gauge\nlumatrix_http_requests_waiting %zu\n"
		   "# HELP lumatrix_http_connections_served Connections being served, by class "
		   "(watchers: event feeds, streams, long-polls).\n"
		   "# TYPE lumatrix_http_connections_served gauge\n"
		   "lumatrix_http_connections_served{class=\"request\"} %zu\n"
		   "lumatrix_http_connections_served{class=\"watcher\"} %zu\n",
		gs->pending, gs->accepted, gs->refused_limit, gs->refused_framing, gs->timed_out,
		s->requests_waiting, gs->served, gs->watchers);
	fprintf(f, "# TYPE lumatrix_http_requests_total counter\nlumatrix_http_requests_total %lu\n"
		   "# TYPE lumatrix_uptime_seconds gauge\nlumatrix_uptime_seconds %.3f\n",
		s->requests, s->uptime);
}

char *lmd_metrics_text(const struct lmd_metrics_sources *s, size_t *len)
{
	struct lmd_worker_metrics m;
	char *buf = NULL;
	*len = 0;
	FILE *f = open_memstream(&buf, len);
	if (!f)
		return NULL;
	lmd_workers_metrics(s->workers, &m);
	write_jobs(f, s);
	write_workers(f, &m);
	write_stages(f, &m);
	write_memory(f, s, &m);
	write_http(f, s);
	if (s->farm_metrics)
		s->farm_metrics(s->farm_ud, f);
	if (fclose(f)) {
		free(buf);
		return NULL;
	}
	return buf;
}
