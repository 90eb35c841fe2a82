// rig/udev/70-hapticrig.rules grants the rig's VID:PIDs (the protocol
// header's) to group plugdev and never makes a node world-writable.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "hapticrig_protocol.h"

namespace {

std::vector<std::string> RuleLines() {
  std::ifstream in(std::string(HAPTICRIG_SOURCE_DIR) + "/rig/udev/70-hapticrig.rules");
  EXPECT_TRUE(in.good());
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  }
  return lines;
}

std::string Hex4(unsigned v) {
  char b[8];
  std::snprintf(b, sizeof b, "%04x", v);
  return b;
}

TEST(UdevRule, GrantsBothRigIdsToPlugdevWithoutWorldAccess) {
  const auto lines = RuleLines();
  ASSERT_EQ(lines.size(), 2u);
  const std::string vid = "{idVendor}==\"" + Hex4(HR_USB_VID) + "\"";
  EXPECT_NE(lines[0].find("SUBSYSTEM==\"hidraw\""), std::string::npos);
  EXPECT_NE(lines[0].find(vid), std::string::npos);
  EXPECT_NE(lines[0].find("{idProduct}==\"" + Hex4(HR_USB_PID_HID) + "\""), std::string::npos);
  EXPECT_NE(lines[1].find("SUBSYSTEM==\"usb\""), std::string::npos);
  EXPECT_NE(lines[1].find(vid), std::string::npos);
  EXPECT_NE(lines[1].find("{idProduct}==\"" + Hex4(HR_USB_PID_VENDOR) + "\""), std::string::npos);
  for (const auto& line : lines) {
    EXPECT_NE(line.find("GROUP=\"plugdev\""), std::string::npos) << line;
    EXPECT_NE(line.find("MODE=\"0660\""), std::string::npos) << line;
    EXPECT_EQ(line.find("0666"), std::string::npos) << line;
  }
}

}  // namespace
