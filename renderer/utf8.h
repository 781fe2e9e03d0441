/* utf8.h -- keeping text valid UTF-8 wherever it is cut or passed on.
 *
 * Error messages quote what they were given (a method name, a URL, a
 * glTF URI, the JSON parser's "near" text) and are cut to fit buffers;
 * either can leave bytes that are not UTF-8, and a JSON library refuses
 * such a string outright (the daemon's reply could not be built and the
 * client got nothing).  These helpers cut on character boundaries and
 * write undecodable bytes as the four characters \xHH.  Pure; safe from
 * any thread.
 */
#ifndef LM_UTF8_H
#define LM_UTF8_H

#include <stddef.h>

/* The length of the valid UTF-8 sequence at s[0..n) (1..4), or 0 if s
 * does not start one (overlong forms, surrogates and code points above
 * U+10FFFF are not valid). */
size_t lm_utf8_seq(const unsigned char *s, size_t n);
/* 1 if s[0..n) is valid UTF-8 (NUL bytes count as invalid). */
int lm_utf8_valid(const char *s, size_t n);
/* Copies the NUL-terminated src into dst[0..dstlen): valid characters as
 * they are, every other byte (and control characters other than tab) as
 * \xHH, stopping before a character that would not fit.  dst is always
 * terminated (dstlen > 0).  Returns the length written. */
size_t lm_utf8_clean(char *dst, size_t dstlen, const char *src);
/* Cuts a trailing incomplete character off s (in place), e.g. after a
 * truncating snprintf. */
void lm_utf8_trim(char *s);

#endif
