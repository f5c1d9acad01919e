/* A small C host for mrldm: a main-lane platoon of five cars and one merger
 * on a ramp, integrated with the accelerations `mrldm serve` returns.
 *
 *   cargo build --release -p mrldm-c
 *   cc -O2 -I kits/c/include examples/c-host/main.c target/release/libmrldm_host.a -lpthread -ldl -lm -o c-host
 *   ./target/release/mrldm serve --prefix chost &      # terminal 1
 *   ./c-host chost 300 1000                             # terminal 2: prefix, steps, deadline (us)
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "mrldm_host.h"

#define N 6
#define DT 0.1

int main(int argc, char **argv) {
    const char *prefix = argc > 1 ? argv[1] : "mrldm";
    int steps = argc > 2 ? atoi(argv[2]) : 300;
    uint64_t deadline_us = argc > 3 ? strtoull(argv[3], NULL, 10) : 1000;
    MrldmHost *host = NULL;
    int rc = mrldm_connect(prefix, N, 0 /* spin */, 10000000000ull, &host);
    if (rc != 0) {
        fprintf(stderr, "connect failed (%d): %s\n", rc, mrldm_last_error(NULL));
        return 2;
    }

    SnapshotHeader header;
    memset(&header, 0, sizeof header);
    header.lane_count = 2;
    header.dt_s = DT;
    header.lanes[0] = (Lane){ .id = 0, .kind = MRLDM_LANE_KIND_MAIN, .merges_into = -1, .center_d_m = 0.0, .width_m = 3.5 };
    header.lanes[1] = (Lane){ .id = 10, .kind = MRLDM_LANE_KIND_RAMP, .merges_into = 0, .center_d_m = -3.5, .width_m = 3.5,
                              .start_s_m = 0.0, .end_s_m = 400.0 };
    if (mrldm_check_road(&header) != MRLDM_OK) {
        fprintf(stderr, "bad road: %s\n", mrldm_last_error(NULL));
        return 2;
    }

    AgentState agents[N];
    memset(agents, 0, sizeof agents);
    for (int i = 0; i < N - 1; i++) {
        agents[i] = (AgentState){ .id = (uint64_t)(i + 1), .lane = 0, .flags = MRLDM_AGENT_CONTROLLED, .profile = (uint32_t)(i % 5),
                                  .s_m = 150.0 - 35.0 * i, .d_m = 0.0, .v_mps = 25.0, .length_m = 4.8, .width_m = 1.9 };
    }
    agents[N - 1] = (AgentState){ .id = 100, .lane = 10, .flags = MRLDM_AGENT_MERGING, .s_m = 60.0, .d_m = -3.5,
                                  .v_mps = 22.0, .length_m = 4.8, .width_m = 1.9 };

    ResponseHeader response;
    AgentCommand commands[N];
    uint32_t count = 0;
    int answered = 0, timeouts = 0, decisions = 0;
    for (int k = 0; k < steps && !mrldm_termination_requested(); k++) {
        header.sequence = (uint64_t)k + 1;
        header.time_s = k * DT;
        rc = mrldm_step(host, &header, agents, N, deadline_us * 1000, &response, commands, N, &count);
        if (rc == 0) {
            answered++;
            for (uint32_t c = 0; c < count; c++) {
                for (int i = 0; i < N; i++) {
                    if (agents[i].id == commands[c].id) agents[i].a_mps2 = commands[c].accel_mps2;
                }
                if (commands[c].decision != MRLDM_DECISION_NONE) decisions++;
            }
        } else if (rc == 1) {
            timeouts++;
        } else {
            fprintf(stderr, "step failed (%d): %s\n", rc, mrldm_last_error(host));
            mrldm_close(host);
            return 3;
        }
        for (int i = 0; i < N; i++) {
            double v = agents[i].v_mps + agents[i].a_mps2 * DT;
            if (v < 0) v = 0;
            agents[i].s_m += 0.5 * (agents[i].v_mps + v) * DT;
            agents[i].v_mps = v;
        }
    }
    printf("answered %d timeouts %d lag_decisions %d protocol %u\n", answered, timeouts, decisions, mrldm_protocol_version());
    mrldm_close(host);
    return 0;
}
