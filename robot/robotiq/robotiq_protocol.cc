#include "robot/robotiq/robotiq_protocol.h"

#include <cstdio>

namespace tongs::robot::robotiq {

Registers8 PackRegisters(const Bytes16& b) {
  Registers8 r;
  for (int k = 0; k < 8; ++k) r[k] = static_cast<uint16_t>((b[2 * k] << 8) | b[2 * k + 1]);
  return r;
}

Bytes16 UnpackRegisters(const Registers8& r) {
  Bytes16 b;
  for (int k = 0; k < 8; ++k) {
    b[2 * k] = static_cast<uint8_t>(r[k] >> 8);
    b[2 * k + 1] = static_cast<uint8_t>(r[k] & 0xFF);
  }
  return b;
}

Bytes16 EncodeRequest(Model model, const Request& r) {
  Bytes16 b{};
  b[0] = static_cast<uint8_t>((r.act ? 0x01 : 0) | (r.gto ? 0x08 : 0) | (r.atr ? 0x10 : 0));
  if (model == Model::k3Finger) b[0] |= static_cast<uint8_t>((static_cast<uint8_t>(r.mode) & 3) << 1);
  if (model == Model::k2F85 && r.ard) b[0] |= 0x20;
  b[3] = r.position;
  b[4] = r.speed;
  b[5] = r.force;
  return b;
}

Request DecodeRequest(Model model, const Bytes16& b) {
  Request r;
  r.act = b[0] & 0x01;
  r.gto = b[0] & 0x08;
  r.atr = b[0] & 0x10;
  if (model == Model::k3Finger) r.mode = static_cast<Mode3f>((b[0] >> 1) & 3);
  if (model == Model::k2F85) r.ard = b[0] & 0x20;
  r.position = b[3];
  r.speed = b[4];
  r.force = b[5];
  return r;
}

Status DecodeStatus(Model model, const Bytes16& b) {
  Status s;
  s.act = b[0] & 0x01;
  s.gto = b[0] & 0x08;
  if (model == Model::k3Finger) {
    s.mode = (b[0] >> 1) & 3;
    s.imc = (b[0] >> 4) & 3;
    s.sta = (b[0] >> 6) & 3;
    for (int i = 0; i < 4; ++i) s.detect[i] = (b[1] >> (2 * i)) & 3;
    s.fault = b[2];
  } else {
    s.imc = (b[0] >> 4) & 3;         // 2F gSTA: activation status
    const uint8_t obj = (b[0] >> 6) & 3;  // gOBJ
    s.detect[0] = obj;
    // Map gOBJ onto the 3F gSTA meaning: 0 moving, 2 stopped by an object, 3 at target.
    s.sta = obj == 0 ? 0 : (obj == 3 ? 3 : 2);
    s.fault = b[2] & 0x0F;  // low nibble gFLT; high nibble kFLT (controller)
  }
  s.position_echo = b[3];
  s.position = b[4];
  s.current = b[5];
  return s;
}

Bytes16 EncodeStatus(Model model, const Status& s) {
  Bytes16 b{};
  b[0] = static_cast<uint8_t>((s.act ? 0x01 : 0) | (s.gto ? 0x08 : 0) | ((s.imc & 3) << 4));
  if (model == Model::k3Finger) {
    b[0] |= static_cast<uint8_t>(((s.mode & 3) << 1) | ((s.sta & 3) << 6));
    for (int i = 0; i < 4; ++i) b[1] |= static_cast<uint8_t>((s.detect[i] & 3) << (2 * i));
  } else {
    b[0] |= static_cast<uint8_t>((s.detect[0] & 3) << 6);
  }
  b[2] = s.fault;
  b[3] = s.position_echo;
  b[4] = s.position;
  b[5] = s.current;
  // 3F: fingers B and C mirror A in pinch / basic mode without individual control.
  if (model == Model::k3Finger)
    for (int f = 1; f < 3; ++f) {
      b[3 + 3 * f] = s.position_echo;
      b[4 + 3 * f] = s.position;
      b[5 + 3 * f] = s.current;
    }
  return b;
}

bool IsPriorityFault(Model model, uint8_t f) {
  if (model == Model::k3Finger) return f == 0x05 || f == 0x06;
  return f == 0x05;
}

std::string FaultDescription(Model model, uint8_t f) {
  const char* what = "unknown fault";
  if (model == Model::k3Finger) {
    switch (f) {
      case 0x00: what = "no fault"; break;
      case 0x05: what = "action delayed, activation must complete first"; break;
      case 0x06: what = "action delayed, mode change must complete first"; break;
      case 0x07: what = "activation bit must be set before action"; break;
      case 0x09: what = "communication chip not ready"; break;
      case 0x0A: what = "mode change fault, interference on scissor (< 20 s)"; break;
      case 0x0B: what = "automatic release in progress"; break;
      case 0x0D: what = "activation fault, check for interference"; break;
      case 0x0E: what = "mode change fault, interference on scissor (> 20 s)"; break;
      case 0x0F: what = "automatic release completed; reset and re-activation required"; break;
      default: break;
    }
  } else {
    switch (f) {
      case 0x00: what = "no fault"; break;
      case 0x05: what = "action delayed, activation must complete first"; break;
      case 0x07: what = "activation bit must be set before action"; break;
      case 0x08: what = "maximum operating temperature exceeded"; break;
      case 0x09: what = "no communication for at least 1 s"; break;
      case 0x0A: what = "under minimum operating voltage"; break;
      case 0x0B: what = "automatic release in progress"; break;
      case 0x0C: what = "internal fault"; break;
      case 0x0D: what = "activation fault"; break;
      case 0x0E: what = "overcurrent triggered"; break;
      case 0x0F: what = "automatic release completed"; break;
      default: break;
    }
  }
  char buf[160];
  std::snprintf(buf, sizeof buf, "0x%02X %s", f, what);
  return buf;
}

RobotError FaultError(Model model, uint8_t f) {
  return MakeRobotError(RobotErrorCode::kGripperFault,
                        model == Model::k3Finger ? "Robotiq 3F" : "Robotiq 2F", " gFLT ",
                        FaultDescription(model, f));
}

namespace {
void Put16(std::string& s, uint16_t v) {
  s.push_back(static_cast<char>(v >> 8));
  s.push_back(static_cast<char>(v & 0xFF));
}
}  // namespace

std::string ModbusWriteMultipleAdu(uint16_t tid, uint8_t unit, uint16_t address,
                                   const uint16_t* regs, uint16_t count) {
  std::string s;
  Put16(s, tid);
  Put16(s, 0);                                          // protocol id
  Put16(s, static_cast<uint16_t>(1 + 1 + 2 + 2 + 1 + 2 * count));  // unit .. data
  s.push_back(static_cast<char>(unit));
  s.push_back(0x10);
  Put16(s, address);
  Put16(s, count);
  s.push_back(static_cast<char>(2 * count));
  for (uint16_t i = 0; i < count; ++i) Put16(s, regs[i]);
  return s;
}

std::string ModbusReadInputAdu(uint16_t tid, uint8_t unit, uint16_t address, uint16_t count) {
  std::string s;
  Put16(s, tid);
  Put16(s, 0);
  Put16(s, 6);
  s.push_back(static_cast<char>(unit));
  s.push_back(0x04);
  Put16(s, address);
  Put16(s, count);
  return s;
}

}  // namespace tongs::robot::robotiq
