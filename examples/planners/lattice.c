/* A planner for castaway in C (protocol v1, docs/EXTERNAL-PLANNERS.md), to show
 * that the protocol is language-neutral: standard C only, no JSON library.
 *
 * It tries each control of the lattice's first step (3 levels per axis: force
 * m*a_max, 27 controls, in lattice order), followed by no control, asks
 * castaway's evaluator for the plan's true objective J and feasibility (the
 * `evaluate` callback), and answers the best feasible plan (status heuristic;
 * time_limit when castaway refuses a callback because the work budget is
 * spent; infeasible when no plan was feasible).
 *
 * Build: cc -O2 -o examples/planners/lattice-c examples/planners/lattice.c
 * Run by solvers/external-lattice-c.toml.
 *
 * castaway writes compact JSON whose keys used here ("type", "id", "horizon",
 * "mass", "max_accel", "feasible", "objective", "error") each occur once per
 * message, so a key scan is enough; a general planner should use a JSON parser.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The text after `"key":` (and blanks) in `line`, or NULL. */
static const char *field(const char *line, const char *key) {
    char pat[64];
    snprintf(pat, sizeof pat, "\"%s\"", key);
    const char *p = strstr(line, pat);
    if (!p) return NULL;
    p += strlen(pat);
    while (*p == ' ' || *p == '\t') p++;
    if (*p != ':') return NULL;
    p++;
    while (*p == ' ' || *p == '\t') p++;
    return p;
}

static double number(const char *line, const char *key, double fallback) {
    const char *p = field(line, key);
    return p ? strtod(p, NULL) : fallback;
}

static int is(const char *line, const char *type) {
    const char *p = field(line, "type");
    size_t n = strlen(type);
    return p && p[0] == '"' && strncmp(p + 1, type, n) == 0 && p[1 + n] == '"';
}

static char *buf = NULL;
static size_t cap = 0;

static const char *next_line(void) {
    if (getline(&buf, &cap, stdin) < 0) exit(0); /* end of file: castaway is gone */
    return buf;
}

static void print_controls(const double *u, int k) {
    printf("[[%.17g,%.17g,%.17g]", u[0], u[1], u[2]);
    for (int i = 1; i < k; i++) printf(",[0,0,0]");
    printf("]");
}

static void solve(const char *line) {
    long long id = (long long)number(line, "id", 0);
    int k = (int)number(line, "horizon", 1);
    double f = number(line, "mass", 1) * number(line, "max_accel", 0);
    double levels[3] = {-f, 0.0, f};
    double best[3] = {0, 0, 0}, best_j = 0;
    int found = 0, cut = 0;
    for (int i = 0; i < 27 && !cut; i++) {
        double u[3] = {levels[i / 9], levels[(i / 3) % 3], levels[i % 3]};
        printf("{\"type\":\"evaluate\",\"id\":%lld,\"controls\":", id);
        print_controls(u, k);
        printf("}\n");
        fflush(stdout);
        const char *reply = next_line();
        const char *err = field(reply, "error");
        if (err && strncmp(err, "null", 4) != 0) {
            cut = 1;
            break;
        }
        const char *feasible = field(reply, "feasible");
        double j = number(reply, "objective", 0);
        if (feasible && strncmp(feasible, "true", 4) == 0 && (!found || j < best_j)) {
            found = 1;
            best_j = j;
            memcpy(best, u, sizeof best);
        }
    }
    printf("{\"type\":\"plan\",\"id\":%lld,\"controls\":", id);
    print_controls(best, k);
    if (found)
        printf(",\"status\":\"%s\",\"objective\":%.17g}\n", cut ? "time_limit" : "heuristic", best_j);
    else
        printf(",\"status\":\"%s\"}\n", cut ? "time_limit" : "infeasible");
    fflush(stdout);
}

int main(void) {
    for (;;) {
        const char *line = next_line();
        if (is(line, "hello")) {
            printf("{\"type\":\"hello\",\"protocol\":1,\"name\":\"lattice-c\"}\n");
        } else if (is(line, "ping")) {
            printf("{\"type\":\"pong\",\"id\":%lld}\n", (long long)number(line, "id", 0));
        } else if (is(line, "solve")) {
            solve(line);
        } else if (is(line, "shutdown")) {
            return 0;
        }
        fflush(stdout);
    }
}
