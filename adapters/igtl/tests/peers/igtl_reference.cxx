// The reference OpenIGTLink library (Debian's libopenigtlink-dev 1.11) on the other end of
// steer's codec (adapters/igtl/tests/igtl_reference.rs).
//
//   igtl_reference pack    > frames   SENSOR, STATUS, POSITION, TRANSFORM, STRING, POINT and IMAGE
//                                     messages packed by the library, with the values below
//   igtl_reference unpack  < frames   every frame unpacked by the library (CRC checked), one JSON
//                                     line per frame with the fields as the library reads them
#include <cstdio>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include "igtlImageMessage.h"
#include "igtlMessageHeader.h"
#include "igtlPointMessage.h"
#include "igtlPositionMessage.h"
#include "igtlSensorMessage.h"
#include "igtlStatusMessage.h"
#include "igtlStringMessage.h"
#include "igtlTransformMessage.h"

static void write(igtl::MessageBase::Pointer m) {
  m->Pack();
  std::fwrite(m->GetPackPointer(), 1, m->GetPackSize(), stdout);
}

static void pack() {
  igtl::SensorMessage::Pointer sensor = igtl::SensorMessage::New();
  sensor->SetDeviceName("Field");
  sensor->SetTimeStamp(100, 0x80000000u);
  sensor->SetLength(3);
  sensor->SetValue(0, 0.01);
  sensor->SetValue(1, -0.02);
  sensor->SetValue(2, 0.043);
  sensor->SetUnit(0x0102030405060708ull);
  write(sensor.GetPointer());

  igtl::StatusMessage::Pointer status = igtl::StatusMessage::New();
  status->SetDeviceName("Stage");
  status->SetTimeStamp(101, 0);
  status->SetCode(igtl::StatusMessage::STATUS_DISABLED);
  status->SetSubCode(-7);
  status->SetErrorName("Overheat");
  status->SetStatusString("coil 3 at 81 C");
  write(status.GetPointer());

  igtl::PositionMessage::Pointer position = igtl::PositionMessage::New();
  position->SetDeviceName("Tracker");
  position->SetTimeStamp(102, 0x40000000u);
  position->SetPackType(igtl::PositionMessage::ALL);
  position->SetPosition(1.5f, -2.0f, 30.0f);
  position->SetQuaternion(0.0f, 0.0f, 0.70710677f, 0.70710677f);
  write(position.GetPointer());

  igtl::TransformMessage::Pointer transform = igtl::TransformMessage::New();
  transform->SetDeviceName("Tip");
  transform->SetTimeStamp(103, 0);
  igtl::Matrix4x4 m = {{0.0f, -1.0f, 0.0f, 10.0f},
                       {1.0f, 0.0f, 0.0f, 20.5f},
                       {0.0f, 0.0f, 1.0f, -3.25f},
                       {0.0f, 0.0f, 0.0f, 1.0f}};
  transform->SetMatrix(m);
  write(transform.GetPointer());

  igtl::StringMessage::Pointer text = igtl::StringMessage::New();
  text->SetDeviceName("Note");
  text->SetTimeStamp(104, 0);
  text->SetEncoding(3);
  text->SetString("needle at target");
  write(text.GetPointer());

  igtl::PointMessage::Pointer point = igtl::PointMessage::New();
  point->SetDeviceName("Targets");
  point->SetTimeStamp(105, 0);
  igtl::PointElement::Pointer e = igtl::PointElement::New();
  e->SetName("entry");
  e->SetGroupName("Fiducial");
  e->SetRGBA(255, 128, 0, 255);
  e->SetPosition(12.5f, -7.0f, 40.0f);
  e->SetRadius(2.0f);
  e->SetOwner("Cam");
  point->AddPointElement(e);
  write(point.GetPointer());

  igtl::ImageMessage::Pointer image = igtl::ImageMessage::New();
  image->SetDeviceName("Cam");
  image->SetTimeStamp(106, 0);
  image->SetDimensions(4, 3, 1);
  image->SetSpacing(0.5f, 0.5f, 1.0f);
  image->SetScalarTypeToUint8();
  image->AllocateScalars();
  unsigned char* px = static_cast<unsigned char*>(image->GetScalarPointer());
  for (int i = 0; i < 12; ++i) px[i] = static_cast<unsigned char>(17 * i);
  write(image.GetPointer());
}

static std::string quoted(const char* s) {
  std::string out = "\"";
  for (const char* c = s; *c; ++c) {
    if (*c == '"' || *c == '\\') out += '\\';
    out += *c;
  }
  return out + "\"";
}

static int unpack() {
  for (;;) {
    igtl::MessageHeader::Pointer header = igtl::MessageHeader::New();
    header->InitPack();
    size_t got = std::fread(header->GetPackPointer(), 1, header->GetPackSize(), stdin);
    if (got == 0) return 0;
    if (got != static_cast<size_t>(header->GetPackSize())) return 2;
    header->Unpack();
    std::string type = header->GetDeviceType();
    igtl::MessageBase::Pointer msg;
    if (type == "SENSOR") msg = igtl::SensorMessage::New().GetPointer();
    else if (type == "STATUS") msg = igtl::StatusMessage::New().GetPointer();
    else if (type == "POSITION") msg = igtl::PositionMessage::New().GetPointer();
    else if (type == "TRANSFORM") msg = igtl::TransformMessage::New().GetPointer();
    else if (type == "STRING") msg = igtl::StringMessage::New().GetPointer();
    else if (type == "POINT") msg = igtl::PointMessage::New().GetPointer();
    else if (type == "IMAGE") msg = igtl::ImageMessage::New().GetPointer();
    else msg = igtl::MessageBase::New();
    msg->SetMessageHeader(header);
    msg->AllocatePack();
    if (msg->GetPackBodySize() > 0 &&
        std::fread(msg->GetPackBodyPointer(), 1, msg->GetPackBodySize(), stdin) !=
            static_cast<size_t>(msg->GetPackBodySize()))
      return 3;
    int flags = msg->Unpack(1);
    unsigned int sec = 0, frac = 0;
    header->GetTimeStamp(&sec, &frac);
    std::printf("{\"kind\":%s,\"device\":%s,\"seconds\":%u,\"fraction\":%u,\"crc_ok\":%s",
                quoted(type.c_str()).c_str(), quoted(header->GetDeviceName()).c_str(), sec, frac,
                (flags & igtl::MessageHeader::UNPACK_BODY) ? "true" : "false");
    if (flags & igtl::MessageHeader::UNPACK_BODY) {
      if (type == "SENSOR") {
        igtl::SensorMessage* s = static_cast<igtl::SensorMessage*>(msg.GetPointer());
        std::printf(",\"unit\":%llu,\"values\":[", static_cast<unsigned long long>(s->GetUnit()));
        for (unsigned int i = 0; i < s->GetLength(); ++i)
          std::printf("%s%.17g", i ? "," : "", s->GetValue(i));
        std::printf("]");
      } else if (type == "STATUS") {
        igtl::StatusMessage* s = static_cast<igtl::StatusMessage*>(msg.GetPointer());
        std::printf(",\"code\":%d,\"subcode\":%lld,\"error_name\":%s,\"message\":%s", s->GetCode(),
                    static_cast<long long>(s->GetSubCode()), quoted(s->GetErrorName()).c_str(),
                    quoted(s->GetStatusString()).c_str());
      } else if (type == "POSITION") {
        igtl::PositionMessage* s = static_cast<igtl::PositionMessage*>(msg.GetPointer());
        float p[3], q[4];
        s->GetPosition(p);
        s->GetQuaternion(q);
        std::printf(",\"position\":[%.9g,%.9g,%.9g],\"quaternion\":[%.9g,%.9g,%.9g,%.9g]", p[0], p[1],
                    p[2], q[0], q[1], q[2], q[3]);
      } else if (type == "TRANSFORM") {
        igtl::TransformMessage* s = static_cast<igtl::TransformMessage*>(msg.GetPointer());
        igtl::Matrix4x4 m;
        s->GetMatrix(m);
        std::printf(",\"values\":[%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g]",
                    m[0][0], m[1][0], m[2][0], m[0][1], m[1][1], m[2][1], m[0][2], m[1][2], m[2][2],
                    m[0][3], m[1][3], m[2][3]);
      } else if (type == "STRING") {
        igtl::StringMessage* s = static_cast<igtl::StringMessage*>(msg.GetPointer());
        std::printf(",\"encoding\":%u,\"text\":%s", s->GetEncoding(), quoted(s->GetString()).c_str());
      } else if (type == "POINT") {
        igtl::PointMessage* s = static_cast<igtl::PointMessage*>(msg.GetPointer());
        std::printf(",\"points\":[");
        for (int i = 0; i < s->GetNumberOfPointElement(); ++i) {
          igtl::PointElement::Pointer e;
          s->GetPointElement(i, e);
          igtlUint8 c[4];
          float p[3];
          e->GetRGBA(c);
          e->GetPosition(p);
          std::printf("%s{\"name\":%s,\"group\":%s,\"rgba\":[%u,%u,%u,%u],\"position\":[%.9g,%.9g,%.9g],"
                      "\"radius\":%.9g,\"owner\":%s}",
                      i ? "," : "", quoted(e->GetName()).c_str(), quoted(e->GetGroupName()).c_str(), c[0],
                      c[1], c[2], c[3], p[0], p[1], p[2], e->GetRadius(), quoted(e->GetOwner()).c_str());
        }
        std::printf("]");
      } else if (type == "IMAGE") {
        igtl::ImageMessage* s = static_cast<igtl::ImageMessage*>(msg.GetPointer());
        int d[3];
        float sp[3];
        s->GetDimensions(d);
        s->GetSpacing(sp);
        std::printf(",\"size\":[%d,%d,%d],\"spacing\":[%.9g,%.9g,%.9g],\"scalar_type\":%d,\"data\":[", d[0],
                    d[1], d[2], sp[0], sp[1], sp[2], s->GetScalarType());
        const unsigned char* px = static_cast<const unsigned char*>(s->GetScalarPointer());
        int n = d[0] * d[1] * d[2] * s->GetNumComponents() * s->GetScalarSize();
        for (int i = 0; i < n; ++i) std::printf("%s%u", i ? "," : "", px[i]);
        std::printf("]");
      }
    }
    std::printf("}\n");
  }
}

int main(int argc, char** argv) {
  if (argc == 2 && std::strcmp(argv[1], "pack") == 0) {
    pack();
    return 0;
  }
  if (argc == 2 && std::strcmp(argv[1], "unpack") == 0) return unpack();
  std::fprintf(stderr, "usage: igtl_reference pack|unpack\n");
  return 1;
}
