#include "method_local.h"
#include "util.h"
#include <errno.h>
int lm_method_lightslice(struct lm_job *j)
{
	lm_seterr(j->err, j->errlen, "lightslice: not yet");
	return -ENOSYS;
}
