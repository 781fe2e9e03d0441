/* auth.h -- who may call the daemon: bearer tokens from --token-file.
 *
 * The file holds one client per line, "NAME SCOPE TOKEN" separated by
 * blanks; SCOPE is "submit" (submit, upload, cancel, delete and read) or
 * "read" (GET and HEAD only); a line whose first non-blank character
 * is '#' is a comment, blank lines are skipped.  A '#' anywhere else is
 * part of its field: a token is its whole third field, 16..LMD_TOKEN_MAX
 * printable characters without blanks.  Errors never quote a field (on a
 * malformed line any of them could be a token): they name the line.  Tokens are compared in constant time (lmd_ct_equal) and never
 * logged: callers log the token's NAME.  The table is read once at start
 * and never changes, so any thread may look tokens up without a lock.
 */
#ifndef LMD_AUTH_H
#define LMD_AUTH_H

#include <stddef.h>

#define LMD_TOKEN_MAX 256

enum lmd_scope { LMD_SCOPE_READ = 1, LMD_SCOPE_SUBMIT = 2 };

struct lmd_token {
	char name[64];
	enum lmd_scope scope;
	int line;                           /* in the file */
	size_t len;
	unsigned char token[LMD_TOKEN_MAX]; /* zero past len */
};

struct lmd_auth;

/* Parses text (a token file's contents; path only names it in errors).
 * Returns the table (the caller destroys it), or NULL with err set to
 * "PATH:LINE: what is wrong" for the first bad line, a duplicate name or
 * token, or a file without any token. */
struct lmd_auth *lmd_auth_parse(const char *text, const char *path, char *err, size_t errlen);
/* Reads and parses the file at path; NULL with err set when unreadable or
 * malformed. */
struct lmd_auth *lmd_auth_load(const char *path, char *err, size_t errlen);
void lmd_auth_destroy(struct lmd_auth *a);
size_t lmd_auth_count(const struct lmd_auth *a);

/* The entry whose token equals tok[0..len), or NULL.  Every entry is
 * compared in full whichever matches (none returns early), so the time
 * taken says nothing about which prefix of which token was right.  If
 * touched is not NULL, the number of token bytes compared is added to it
 * (the tests check that it never depends on the input). */
const struct lmd_token *lmd_auth_find(const struct lmd_auth *a, const char *tok, size_t len,
				      size_t *touched);

/* 1 if a[0..alen) equals b[0..blen), else 0, in time that depends only
 * on LMD_TOKEN_MAX: both are read as LMD_TOKEN_MAX bytes (zero past their
 * ends), differences are ORed together without a branch on the data, and
 * the lengths are compared the same way.  A side longer than
 * LMD_TOKEN_MAX never matches.  touched as for lmd_auth_find. */
int lmd_ct_equal(const void *a, size_t alen, const void *b, size_t blen, size_t *touched);

#endif
