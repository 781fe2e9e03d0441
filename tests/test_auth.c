/* test_auth.c -- the token table and its constant-time comparison
 * (server/auth.h). */
#include "test.h"
#include "../server/auth.h"

#include <string.h>

LM_TEST(auth_parse_and_errors)
{
	char err[512];
	struct lmd_auth *a = lmd_auth_parse("# clients\n\n"
					    "alice submit 0123456789abcdef-alice\n"
					    "  # the renderer's\n"
					    "  bob\tread 0123456789abcdef-bob\n"
					    "carol read 0123456789#bcdef-carol\n",
					    "tokens", err, sizeof(err));
	LM_CHECK(a, "good file refused: %s", err);
	LM_CHECK(lmd_auth_count(a) == 3, "%zu tokens", lmd_auth_count(a));
	/* a '#' inside a token is part of it: the whole field is the token */
	const struct lmd_token *t = lmd_auth_find(a, "0123456789#bcdef-carol", 22, NULL);
	LM_CHECK(t && !strcmp(t->name, "carol"), "carol's token with a '#' not found whole");
	LM_CHECK(!lmd_auth_find(a, "0123456789", 10, NULL), "the part before '#' matched");
	t = lmd_auth_find(a, "0123456789abcdef-bob", 20, NULL);
	LM_CHECK(t && t->line == 5, "bob's line %d, expected 5", t ? t->line : -1);
	LM_CHECK(t && !strcmp(t->name, "bob") && t->scope == LMD_SCOPE_READ, "bob not found");
	t = lmd_auth_find(a, "0123456789abcdef-alice", 22, NULL);
	LM_CHECK(t && !strcmp(t->name, "alice") && t->scope == LMD_SCOPE_SUBMIT, "alice not found");
	LM_CHECK(!lmd_auth_find(a, "0123456789abcdef-alic", 21, NULL), "a prefix matched");
	LM_CHECK(!lmd_auth_find(a, "0123456789abcdef-alicex", 23, NULL), "a longer token matched");
	LM_CHECK(!lmd_auth_find(a, "", 0, NULL), "the empty token matched");
	lmd_auth_destroy(a);

	/* Errors name the line and the field, never a field's text: each
	 * line below holds a would-be token, SECRET...,  in some field. */
	static const struct { const char *text, *want; } bad[] = {
		{ "a submit 0123456789abcdef\nb read\n", "tokens:2: expected NAME SCOPE TOKEN, got 2" },
		{ "a SECRET0123456789abcdef submit\n", "tokens:1: the scope (second field) is neither" },
		{ "#\na submit SECRET\n", "tokens:2: the token (third field) has 6 characters" },
		{ "a submit SECRET0123456789abcdef x\n", "tokens:1: expected NAME SCOPE TOKEN, got 4" },
		{ "a submit SECRET0123456789abcdef # note\n", "tokens:1: expected NAME SCOPE TOKEN, got 5" },
		{ "a submit 0123456789abcdef\na read SECRET0123456789abcdeg\n",
		  "tokens:2: the name is the one of line 1" },
		{ "a submit SECRET0123456789abcdef\nb read SECRET0123456789abcdef\n",
		  "tokens:2: the token is the one of line 1" },
		{ "SECRET/0123456789abcdef submit SECRET0123456789\n",
		  "tokens:1: the name (first field) is not" },
		{ "a submit SECRET0123456789abc\x01" "ef\n", "tokens:1: the token (third field) holds a byte" },
		{ "# nothing\n", "tokens: no tokens" },
	};
	for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); i++) {
		err[0] = 0;
		a = lmd_auth_parse(bad[i].text, "tokens", err, sizeof(err));
		LM_CHECK(!a, "bad file %zu accepted", i);
		LM_CHECK(strstr(err, bad[i].want), "file %zu: error '%s', expected '%s'", i, err,
			 bad[i].want);
		LM_CHECK(!strstr(err, "SECRET"), "file %zu: the error quotes a field: %s", i, err);
	}
}

/* The comparison reads the same number of bytes, LMD_TOKEN_MAX, however
 * much of the secret the guess gets right (a prefix of 0, 1, ..., all of
 * it), however long the guess is, and whichever entry of the table
 * matches: nothing in the work done depends on the matched prefix. */
LM_TEST(auth_constant_time_compare)
{
	char secret[LMD_TOKEN_MAX + 1], guess[LMD_TOKEN_MAX + 8];
	for (int i = 0; i < LMD_TOKEN_MAX; i++)
		secret[i] = (char)('!' + (i * 7) % 90);
	secret[LMD_TOKEN_MAX] = 0;
	size_t slen = 40;
	for (size_t p = 0; p <= slen; p++) {
		memcpy(guess, secret, slen);
		if (p < slen)
			guess[p] ^= 1; /* the first p bytes right */
		size_t touched = 0;
		int eq = lmd_ct_equal(guess, slen, secret, slen, &touched);
		LM_CHECK(eq == (p == slen), "prefix %zu: equal=%d", p, eq);
		LM_CHECK(touched == LMD_TOKEN_MAX, "prefix %zu: %zu bytes compared, not %d", p,
			 touched, LMD_TOKEN_MAX);
	}
	/* every byte takes part: a difference at any position is seen */
	for (size_t p = 0; p < LMD_TOKEN_MAX; p++) {
		memcpy(guess, secret, LMD_TOKEN_MAX);
		guess[p] ^= 0x20;
		LM_CHECK(!lmd_ct_equal(guess, LMD_TOKEN_MAX, secret, LMD_TOKEN_MAX, NULL),
			 "a difference at byte %zu was missed", p);
	}
	LM_CHECK(lmd_ct_equal(secret, LMD_TOKEN_MAX, secret, LMD_TOKEN_MAX, NULL), "max length");
	for (size_t gl = 0; gl < sizeof(guess); gl += 13) {
		size_t touched = 0;
		memcpy(guess, secret, gl < LMD_TOKEN_MAX ? gl : LMD_TOKEN_MAX);
		LM_CHECK(!lmd_ct_equal(guess, gl, secret, slen, &touched) || gl == slen,
			 "length %zu matched length %zu", gl, slen);
		LM_CHECK(touched == LMD_TOKEN_MAX, "guess of %zu: %zu bytes compared", gl, touched);
	}

	char err[256];
	struct lmd_auth *a = lmd_auth_parse("a submit AAAAAAAAAAAAAAAAAAAA\n"
					    "b read BBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBB\n"
					    "c read CCCCCCCCCCCCCCCC\n",
					    "t", err, sizeof(err));
	LM_CHECK(a, "%s", err);
	const char *tries[] = { "AAAAAAAAAAAAAAAAAAAA", "BBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBB",
				"CCCCCCCCCCCCCCCC", "AAAAAAAAAAAAAAAAAAAB", "x", "" };
	for (size_t i = 0; i < 6; i++) {
		size_t touched = 0;
		const struct lmd_token *t = lmd_auth_find(a, tries[i], strlen(tries[i]), &touched);
		LM_CHECK((t != NULL) == (i < 3), "try %zu: found=%d", i, t != NULL);
		LM_CHECK(touched == 3 * LMD_TOKEN_MAX, "try %zu: %zu bytes compared, not %d", i,
			 touched, 3 * LMD_TOKEN_MAX);
	}
	lmd_auth_destroy(a);
}
