// A CycloneDDS peer of the Go2's low-level topics, for tests/cyclone_interop.rs, which builds
// it with the C types `idlc` generates from unitree_go.idl and links it with -lddsc.
//
//   peer DOMAIN SECONDS COUNT lowcmd|lowstate
//
// On DOMAIN it publishes a LowState_ on rt/lowstate every 10 ms, with a deterministic and
// distinct value in every field (fill_low_state, seed PEER_SEED), and subscribes rt/lowcmd and
// rt/lowstate (ignoring its own writer). Each sample received is printed as one line,
// `lowcmd HEX` or `lowstate HEX`: the hex of the C struct it was taken into, zeroed first so
// that its padding is zero, i.e. the image the robot computes the CRC over. It exits 0 once it
// has printed COUNT samples of the kind named last, or 2 after SECONDS. Status lines:
// `started cyclonedds VERSION domain D`, `matched TOPIC reader|writer`, `done`.
//
// The QoS are the robot's: writers RELIABLE (100 ms), KEEP_LAST(1), VOLATILE; readers
// BEST_EFFORT, KEEP_LAST(1), VOLATILE. The network interface comes from CYCLONEDDS_URI.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dds/dds.h"
#include "dds/version.h"
#include "unitree_go.h"

typedef unitree_go_msg_dds__LowCmd_ LowCmd;
typedef unitree_go_msg_dds__LowState_ LowState;
typedef unitree_go_msg_dds__MotorState_ MotorState;

// The C layouts the Go2 SDK computes its CRC over.
_Static_assert(sizeof(LowCmd) == 812, "LowCmd_ is 812 bytes in C");
_Static_assert(sizeof(LowState) == 1180, "LowState_ is 1180 bytes in C");

// The seed of the peer's LowState_; the test's PEER_SEED.
#define PEER_SEED 1u

// The deterministic values: the k-th scalar in field order, k counting up from the seed, is
// (uint8_t)k, (int16_t)(-1000 - k), (uint16_t)(1000 + k), (int32_t)(-100000 - k),
// 0xA5000000 + k, or ±(k + 0.25) (negative for odd k) as a float. The test has the same.
static uint32_t k;
static uint8_t u8(void) { return (uint8_t)k++; }
static int16_t i16(void) { return (int16_t)(-1000 - (int32_t)k++); }
static uint16_t u16(void) { return (uint16_t)(1000 + k++); }
static int32_t i32(void) { return -100000 - (int32_t)k++; }
static uint32_t u32(void) { return 0xA5000000u + k++; }
static float f32(void) {
  uint32_t n = k++;
  return (n & 1 ? -1.0f : 1.0f) * ((float)n + 0.25f);
}

#define FILL(array, next) \
  for (size_t i = 0; i < sizeof(array) / sizeof((array)[0]); i++) (array)[i] = next()

static void fill_motor_state(MotorState *m) {
  m->mode = u8();
  m->q = f32();
  m->dq = f32();
  m->ddq = f32();
  m->tau_est = f32();
  m->q_raw = f32();
  m->dq_raw = f32();
  m->ddq_raw = f32();
  m->temperature = u8();
  m->lost = u32();
  FILL(m->reserve, u32);
}

static void fill_low_state(LowState *s, uint32_t seed) {
  k = seed;
  FILL(s->head, u8);
  s->level_flag = u8();
  s->frame_reserve = u8();
  FILL(s->sn, u32);
  FILL(s->version, u32);
  s->bandwidth = u16();
  FILL(s->imu_state.quaternion, f32);
  FILL(s->imu_state.gyroscope, f32);
  FILL(s->imu_state.accelerometer, f32);
  FILL(s->imu_state.rpy, f32);
  s->imu_state.temperature = u8();
  for (int i = 0; i < 20; i++) fill_motor_state(&s->motor_state[i]);
  s->bms_state.version_high = u8();
  s->bms_state.version_low = u8();
  s->bms_state.status = u8();
  s->bms_state.soc = u8();
  s->bms_state.current = i32();
  s->bms_state.cycle = u16();
  FILL(s->bms_state.bq_ntc, u8);
  FILL(s->bms_state.mcu_ntc, u8);
  FILL(s->bms_state.cell_vol, u16);
  FILL(s->foot_force, i16);
  FILL(s->foot_force_est, i16);
  s->tick = u32();
  FILL(s->wireless_remote, u8);
  s->bit_flag = u8();
  s->adc_reel = f32();
  s->temperature_ntc1 = u8();
  s->temperature_ntc2 = u8();
  s->power_v = f32();
  s->power_a = f32();
  FILL(s->fan_frequency, u16);
  s->reserve = u32();
  s->crc = u32();
}

static void print_hex(const char *kind, const void *sample, size_t size) {
  printf("%s ", kind);
  for (size_t i = 0; i < size; i++) printf("%02x", ((const unsigned char *)sample)[i]);
  printf("\n");
  fflush(stdout);
}

// Takes the next sample of `reader` into `sample` (zeroed first) and prints it; 1 if one came.
static int take(dds_entity_t reader, void *sample, size_t size, const char *kind) {
  void *samples[1] = {sample};
  dds_sample_info_t info;
  memset(sample, 0, size);
  if (dds_take(reader, samples, &info, 1, 1) <= 0 || !info.valid_data) return 0;
  print_hex(kind, sample, size);
  return 1;
}

// Prints `matched TOPIC ROLE` the first time `entity` has a match.
static void report_match(dds_entity_t entity, int is_writer, const char *topic, int *reported) {
  uint32_t count = 0;
  if (is_writer) {
    dds_publication_matched_status_t status;
    if (dds_get_publication_matched_status(entity, &status) == 0) count = status.current_count;
  } else {
    dds_subscription_matched_status_t status;
    if (dds_get_subscription_matched_status(entity, &status) == 0) count = status.current_count;
  }
  if (count > 0 && !*reported) {
    printf("matched %s %s\n", topic, is_writer ? "writer" : "reader");
    fflush(stdout);
    *reported = 1;
  }
}

static dds_entity_t check(dds_entity_t entity, const char *what) {
  if (entity < 0) {
    fprintf(stderr, "peer: %s: %s\n", what, dds_strretcode(entity));
    exit(1);
  }
  return entity;
}

int main(int argc, char **argv) {
  if (argc != 5 || (strcmp(argv[4], "lowcmd") != 0 && strcmp(argv[4], "lowstate") != 0)) {
    fprintf(stderr, "usage: %s DOMAIN SECONDS COUNT lowcmd|lowstate\n", argv[0]);
    return 1;
  }
  dds_domainid_t domain = (dds_domainid_t)atoi(argv[1]);
  dds_time_t end = dds_time() + DDS_SECS(atoi(argv[2]));
  int count = atoi(argv[3]);
  int want_cmd = strcmp(argv[4], "lowcmd") == 0;

  dds_entity_t dp = check(dds_create_participant(domain, NULL, NULL), "participant");
  dds_entity_t cmd_topic = check(
      dds_create_topic(dp, &unitree_go_msg_dds__LowCmd__desc, "rt/lowcmd", NULL, NULL), "topic");
  dds_entity_t state_topic = check(
      dds_create_topic(dp, &unitree_go_msg_dds__LowState__desc, "rt/lowstate", NULL, NULL),
      "topic");

  dds_qos_t *wq = dds_create_qos();
  dds_qset_reliability(wq, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_qset_history(wq, DDS_HISTORY_KEEP_LAST, 1);
  dds_qset_durability(wq, DDS_DURABILITY_VOLATILE);
  dds_qos_t *rq = dds_create_qos();
  dds_qset_reliability(rq, DDS_RELIABILITY_BEST_EFFORT, 0);
  dds_qset_history(rq, DDS_HISTORY_KEEP_LAST, 1);
  dds_qset_durability(rq, DDS_DURABILITY_VOLATILE);
  // The state reader is for the other side's LowState_, not this peer's own.
  dds_qset_ignorelocal(rq, DDS_IGNORELOCAL_PARTICIPANT);

  dds_entity_t state_writer = check(dds_create_writer(dp, state_topic, wq, NULL), "writer");
  dds_entity_t cmd_reader = check(dds_create_reader(dp, cmd_topic, rq, NULL), "reader");
  dds_entity_t state_reader = check(dds_create_reader(dp, state_topic, rq, NULL), "reader");
  dds_delete_qos(wq);
  dds_delete_qos(rq);
  printf("started cyclonedds %s domain %d\n", DDS_VERSION, (int)domain);
  fflush(stdout);

  LowState mine;
  memset(&mine, 0, sizeof mine);
  fill_low_state(&mine, PEER_SEED);
  LowCmd cmd;
  LowState state;
  int cmds = 0, states = 0;
  int matched_writer = 0, matched_cmd = 0, matched_state = 0;
  dds_time_t next_write = 0;
  while (dds_time() < end) {
    if (dds_time() >= next_write) {
      check(dds_write(state_writer, &mine), "write");
      next_write = dds_time() + DDS_MSECS(10);
    }
    report_match(state_writer, 1, "rt/lowstate", &matched_writer);
    report_match(cmd_reader, 0, "rt/lowcmd", &matched_cmd);
    report_match(state_reader, 0, "rt/lowstate", &matched_state);
    cmds += take(cmd_reader, &cmd, sizeof cmd, "lowcmd");
    states += take(state_reader, &state, sizeof state, "lowstate");
    if ((want_cmd ? cmds : states) >= count) {
      printf("done\n");
      fflush(stdout);
      dds_delete(dp);
      return 0;
    }
    dds_sleepfor(DDS_MSECS(1));
  }
  fprintf(stderr, "peer: timed out with %d lowcmd and %d lowstate samples\n", cmds, states);
  dds_delete(dp);
  return 2;
}
