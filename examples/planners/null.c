/* The null planner in C (protocol v1): zero controls, no work, for the protocol
 * overhead benchmark (benches/external.rs compiles it with cc). With an argument
 * N it first makes N evaluate callbacks of the zero plan in every solve. It
 * reads only "type", "id" and "horizon" (castaway writes compact JSON). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static long long number_after(const char *line, const char *key) {
    const char *p = strstr(line, key);
    return p ? strtoll(p + strlen(key), NULL, 10) : 0;
}

int main(int argc, char **argv) {
    int calls = argc > 1 ? atoi(argv[1]) : 0;
    char *line = NULL, *reply = NULL, zero[1024];
    size_t cap = 0, rcap = 0;
    while (getline(&line, &cap, stdin) > 0) {
        if (strncmp(line, "{\"type\":\"hello\"", 15) == 0) {
            fputs("{\"type\":\"hello\",\"protocol\":1,\"name\":\"null-c\"}\n", stdout);
        } else if (strncmp(line, "{\"type\":\"ping\"", 14) == 0) {
            printf("{\"type\":\"pong\",\"id\":%lld}\n", number_after(line, "\"id\":"));
        } else if (strncmp(line, "{\"type\":\"solve\"", 15) == 0) {
            long long id = number_after(line, "\"id\":");
            int k = (int)number_after(line, "\"horizon\":");
            size_t n = 0;
            zero[n++] = '[';
            for (int i = 0; i < k && n < sizeof zero - 16; i++) n += (size_t)sprintf(zero + n, i ? ",[0,0,0]" : "[0,0,0]");
            zero[n++] = ']';
            zero[n] = 0;
            for (int c = 0; c < calls; c++) {
                printf("{\"type\":\"evaluate\",\"id\":%lld,\"controls\":%s}\n", id, zero);
                fflush(stdout);
                if (getline(&reply, &rcap, stdin) <= 0) return 0;
            }
            printf("{\"type\":\"plan\",\"id\":%lld,\"controls\":%s,\"status\":\"heuristic\"}\n", id, zero);
        } else {
            return 0; /* shutdown */
        }
        fflush(stdout);
    }
    return 0;
}
