/* Edge cases of the C host kit against a real `mrldm serve`: empty arrays
 * passed as NULL (valid C, and what most hosts do for "no agents"), NULL
 * where a pointer is required, and a command buffer too small. Built by
 * tests/c_host.rs against the debug library, whose Rust precondition checks
 * abort the process on undefined behaviour such as a NULL slice pointer.
 *
 *   ./edge_cases PREFIX      exit 0 when every case behaves as documented
 */
#include <stdio.h>
#include <string.h>
#include "mrldm_host.h"

static int failures = 0;

static void expect(int got, int want, const char *what) {
    if (got != want) {
        fprintf(stderr, "FAIL %s: got %d, want %d\n", what, got, want);
        failures++;
    } else {
        printf("ok %s\n", what);
    }
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: edge_cases PREFIX\n");
        return 2;
    }
    MrldmHost *host = NULL;
    int rc = mrldm_connect(argv[1], 4, MRLDM_WAIT_SPIN, 10000000000ull, &host);
    if (rc != MRLDM_OK) {
        fprintf(stderr, "connect failed (%d): %s\n", rc, mrldm_last_error(NULL));
        return 2;
    }
    SnapshotHeader header;
    memset(&header, 0, sizeof header);
    header.lane_count = 1;
    header.dt_s = 0.1;
    header.lanes[0] = (Lane){ .id = 0, .kind = MRLDM_LANE_KIND_MAIN, .merges_into = -1, .center_d_m = 0.0, .width_m = 3.5 };
    ResponseHeader response;
    uint32_t count = 99;
    uint64_t deadline_ns = 2000000000ull; /* generous: tests share two cores */

    /* No agents, no command buffer: both arrays NULL. */
    header.sequence = 0;
    rc = mrldm_step(host, &header, NULL, 0, deadline_ns, &response, NULL, 0, &count);
    expect(rc, MRLDM_OK, "NULL agents and NULL commands with counts 0");
    expect((int)count, 0, "no commands for no agents");
    expect((int)response.sequence, 0, "the answer is to sequence 0");

    /* A non-empty array given as NULL is refused, not dereferenced. */
    header.sequence = 1;
    rc = mrldm_step(host, &header, NULL, 3, deadline_ns, &response, NULL, 0, &count);
    expect(rc, MRLDM_INVALID, "NULL agents with a count of 3");
    rc = mrldm_step(host, NULL, NULL, 0, deadline_ns, &response, NULL, 0, &count);
    expect(rc, MRLDM_INVALID, "NULL header");
    rc = mrldm_step(host, &header, NULL, 0, deadline_ns, NULL, NULL, 0, &count);
    expect(rc, MRLDM_INVALID, "NULL response");
    rc = mrldm_step(NULL, &header, NULL, 0, deadline_ns, &response, NULL, 0, &count);
    expect(rc, MRLDM_INVALID, "NULL host");

    /* One controlled agent, but no room for its command. */
    AgentState agent;
    memset(&agent, 0, sizeof agent);
    agent = (AgentState){ .id = 1, .lane = 0, .flags = MRLDM_AGENT_CONTROLLED, .s_m = 0.0, .v_mps = 20.0, .length_m = 4.5, .width_m = 1.8 };
    header.sequence = 2;
    header.time_s = 0.1;
    rc = mrldm_step(host, &header, &agent, 1, deadline_ns, &response, NULL, 0, &count);
    expect(rc, MRLDM_INVALID, "a command and no buffer for it");
    AgentCommand command;
    header.sequence = 3;
    header.time_s = 0.2;
    rc = mrldm_step(host, &header, &agent, 1, deadline_ns, &response, &command, 1, &count);
    expect(rc, MRLDM_OK, "a command and room for it");
    expect((int)count, 1, "one command");

    /* The road is checked without the service, with the rule it breaks. */
    expect(mrldm_check_road(&header), MRLDM_OK, "one main lane is a road");
    expect(mrldm_check_road(NULL), MRLDM_INVALID, "NULL header to check");
    header.lane_count = 2;
    header.lanes[1] = (Lane){ .id = 100, .kind = MRLDM_LANE_KIND_RAMP, .merges_into = 7, .center_d_m = -3.5,
                              .width_m = 3.5, .start_s_m = 0.0, .end_s_m = 250.0 };
    expect(mrldm_check_road(&header), MRLDM_INVALID, "a ramp into no main lane");
    expect(strstr(mrldm_last_error(NULL), "lane 1 (id 100) merges into lane 7") != NULL, 1, "the rule is named");
    header.sequence = 4;
    header.time_s = 0.3;
    rc = mrldm_step(host, &header, &agent, 1, deadline_ns, &response, &command, 1, &count);
    expect(rc, MRLDM_OK, "a step with a bad road is answered");
    expect((response.status & MRLDM_SNAPSHOT_INVALID_ROAD) != 0, 1, "as INVALID_ROAD");

    mrldm_close(host);
    mrldm_close(NULL); /* harmless */
    printf("%d failures\n", failures);
    return failures == 0 ? 0 : 1;
}
