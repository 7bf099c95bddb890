// Robotiq 3-Finger and 2F-85 register maps (robot-protocols §9, §10): pure packing of the 16
// output bytes (robot -> gripper) and decoding of the 16 input bytes, the byte <-> register
// packing (lower-numbered byte in the high half), fault descriptions, and Modbus TCP ADUs for
// golden-byte tests. Shared by the libmodbus client and the loopback server.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "robot/robot_error.h"

namespace tongs::robot::robotiq {

enum class Model : uint8_t { k3Finger, k2F85 };
/// 3F operation modes (rMOD): pinch is the mode the paper uses.
enum class Mode3f : uint8_t { kBasic = 0, kPinch = 1, kWide = 2, kScissor = 3 };

using Bytes16 = std::array<uint8_t, 16>;
using Registers8 = std::array<uint16_t, 8>;

/// register k = (byte[2k] << 8) | byte[2k+1] (§9.2).
Registers8 PackRegisters(const Bytes16& bytes);
Bytes16 UnpackRegisters(const Registers8& regs);

/// Output request (robot -> gripper). Fields the model lacks are ignored when encoding.
struct Request {
  bool act = false;   ///< rACT: activate (0 resets and clears faults)
  bool gto = false;   ///< rGTO: go to the requested position
  bool atr = false;   ///< rATR: automatic release (emergency only)
  bool ard = false;   ///< rARD (2F): auto-release direction, 1 = close
  Mode3f mode = Mode3f::kBasic;  ///< rMOD (3F)
  uint8_t position = 0;  ///< rPR(A): 0 open .. 255 closed
  uint8_t speed = 0;     ///< rSP(A)
  uint8_t force = 0;     ///< rFR(A)
};
Bytes16 EncodeRequest(Model model, const Request& r);
Request DecodeRequest(Model model, const Bytes16& bytes);  ///< the simulator's view

/// Input status (gripper -> robot), both models mapped onto one struct.
struct Status {
  bool act = false;     ///< gACT
  bool gto = false;     ///< gGTO
  uint8_t mode = 0;     ///< gMOD (3F)
  uint8_t imc = 0;      ///< 3F gIMC / 2F gSTA: 0 reset, 1 activating, 2 mode change, 3 done
  uint8_t sta = 0;      ///< 3F gSTA: 0 moving, 1/2 stopped before target, 3 at target (2F: from gOBJ)
  std::array<uint8_t, 4> detect{};  ///< 3F gDTA gDTB gDTC gDTS; 2F: detect[0] = gOBJ
  uint8_t fault = 0;    ///< gFLT
  uint8_t position_echo = 0;  ///< gPR(A)
  uint8_t position = 0;       ///< gPO(A)
  uint8_t current = 0;        ///< gCU(A), ~10 mA per count
  bool activated() const { return act && imc == 3; }
};
Status DecodeStatus(Model model, const Bytes16& bytes);
/// The simulator's encoder of a status (inverse of DecodeStatus).
Bytes16 EncodeStatus(Model model, const Status& s);

/// Fault classes (§9.4, §10): priority faults only delay an action; minor and major ones fail it.
bool IsPriorityFault(Model model, uint8_t fault);
std::string FaultDescription(Model model, uint8_t fault);  ///< "0x0D activation fault ..."
RobotError FaultError(Model model, uint8_t fault);         ///< kGripperFault naming the code

/// Modbus TCP ADUs (MBAP + PDU) as they appear on the wire (§9.5).
std::string ModbusWriteMultipleAdu(uint16_t transaction, uint8_t unit, uint16_t address,
                                   const uint16_t* regs, uint16_t count);
std::string ModbusReadInputAdu(uint16_t transaction, uint8_t unit, uint16_t address,
                               uint16_t count);

}  // namespace tongs::robot::robotiq
