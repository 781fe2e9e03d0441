/* utf8.c -- UTF-8 validation, cleaning and trimming; see utf8.h. */
#include "utf8.h"

#include <stdio.h>
#include <string.h>

size_t lm_utf8_seq(const unsigned char *s, size_t n)
{
	if (!n)
		return 0;
	unsigned c = s[0];
	if (c < 0x80)
		return c ? 1 : 0;
	size_t len = c >= 0xc2 && c <= 0xdf ? 2 : c >= 0xe0 && c <= 0xef ? 3
		   : c >= 0xf0 && c <= 0xf4 ? 4 : 0;
	if (!len || len > n)
		return 0;
	for (size_t i = 1; i < len; i++)
		if ((s[i] & 0xc0) != 0x80)
			return 0;
	/* the second byte's range rules out overlong forms, surrogates and
	 * code points above U+10FFFF */
	if ((c == 0xe0 && s[1] < 0xa0) || (c == 0xed && s[1] > 0x9f) ||
	    (c == 0xf0 && s[1] < 0x90) || (c == 0xf4 && s[1] > 0x8f))
		return 0;
	return len;
}

int lm_utf8_valid(const char *s, size_t n)
{
	const unsigned char *p = (const unsigned char *)s;
	for (size_t i = 0; i < n;) {
		size_t k = lm_utf8_seq(p + i, n - i);
		if (!k)
			return 0;
		i += k;
	}
	return 1;
}

size_t lm_utf8_clean(char *dst, size_t dstlen, const char *src)
{
	const unsigned char *p = (const unsigned char *)src;
	size_t n = strlen(src), o = 0;
	if (!dstlen)
		return 0;
	for (size_t i = 0; i < n;) {
		size_t k = lm_utf8_seq(p + i, n - i);
		if (k && (p[i] >= 0x20 || p[i] == '\t') && p[i] != 0x7f) {
			if (o + k >= dstlen)
				break;
			memcpy(dst + o, p + i, k);
			o += k;
			i += k;
		} else {
			if (o + 4 >= dstlen)
				break;
			snprintf(dst + o, 5, "\\x%02x", p[i]);
			o += 4;
			i++;
		}
	}
	dst[o] = 0;
	return o;
}

void lm_utf8_trim(char *s)
{
	size_t n = strlen(s), i = n;
	/* back over at most three continuation bytes to a lead byte */
	while (i > 0 && n - i < 4 && ((unsigned char)s[i - 1] & 0xc0) == 0x80)
		i--;
	if (i > 0 && (unsigned char)s[i - 1] >= 0xc0) {
		i--;
		if (lm_utf8_seq((unsigned char *)s + i, n - i) != n - i)
			s[i] = 0;
	}
}
